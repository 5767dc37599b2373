//! Fuzzes the delimited-text (XYZ/TXT/CSV/PTS) reader and format sniffing.
#![no_main]

use libfuzzer_sys::fuzz_target;
use plantscan_core::io::{xyz, Format, ReadOptions};

fuzz_target!(|data: &[u8]| {
    let _ = Format::sniff(data);
    let opts = ReadOptions {
        max_elements: 1 << 20,
        ..Default::default()
    };
    if let Ok((cloud, _)) = xyz::parse_xyz_bytes(data, &opts) {
        cloud.validate().expect("reader returned an invalid cloud");
    }
});
