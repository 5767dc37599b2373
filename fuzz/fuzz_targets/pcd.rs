//! Fuzzes the PCD reader (ascii, binary, binary_compressed/LZF).
#![no_main]

use libfuzzer_sys::fuzz_target;
use plantscan_core::io::{pcd, ReadOptions};

fuzz_target!(|data: &[u8]| {
    let opts = ReadOptions {
        max_elements: 1 << 20,
        ..Default::default()
    };
    if let Ok((cloud, _)) = pcd::parse_pcd_bytes(data, &opts) {
        cloud.validate().expect("reader returned an invalid cloud");
        if let Ok(bytes) = pcd::to_pcd_bytes(&cloud, pcd::PcdEncoding::BinaryCompressed, &[]) {
            pcd::parse_pcd_bytes(&bytes, &opts).expect("re-read of written PCD");
        }
    }
});
