//! Fuzzes the PLY reader: any bytes must give a mesh or a typed error,
//! never a panic, a hang or a huge allocation. A successful parse must
//! give a valid mesh that the writer accepts.
#![no_main]

use libfuzzer_sys::fuzz_target;
use plantscan_core::io::{ply, PlyEncoding, ReadOptions, WriteOptions};

fuzz_target!(|data: &[u8]| {
    let opts = ReadOptions {
        max_elements: 1 << 20,
        ..Default::default()
    };
    if let Ok((mesh, report)) = ply::parse_ply_bytes(data, &opts) {
        mesh.validate().expect("reader returned an invalid mesh");
        assert_eq!(
            report.points_in_file,
            mesh.vertices.len() + report.dropped_non_finite
        );
        // Whatever was read can be written and read back identically
        // (NaN-free by the default drop policy; property values may be NaN,
        // so compare the encoded bytes instead of the values).
        for encoding in [PlyEncoding::BinaryLittleEndian, PlyEncoding::Ascii] {
            let wo = WriteOptions {
                encoding,
                ..Default::default()
            };
            if let Ok(bytes) = ply::to_ply_bytes(&mesh, true, &wo) {
                let (again, _) =
                    ply::parse_ply_bytes(&bytes, &opts).expect("re-read of written PLY");
                let bytes2 = ply::to_ply_bytes(&again, true, &wo).expect("re-write");
                assert_eq!(bytes, bytes2, "write/read/write is not stable");
            }
        }
    }
});
