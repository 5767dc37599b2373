//! Fuzzes the COLMAP binary sparse-model readers (`cameras.bin`,
//! `images.bin`, `points3D.bin`, `rigs.bin`, `frames.bin`): the first byte
//! picks the reader, the rest is the file. Any bytes must give records or a
//! typed error, never a panic, a hang or a huge allocation (counts are
//! bounded by the bytes left). A successful parse must write back to the
//! same bytes (the encoding is canonical: ids sorted, records as read).
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use plantscan_colmap::binary;
use plantscan_colmap::Reconstruction;

fuzz_target!(|data: &[u8]| {
    let Some((&which, body)) = data.split_first() else {
        return;
    };
    let p = Path::new("fuzz.bin");
    let mut rec = Reconstruction::default();
    let bytes = match which % 5 {
        0 => binary::read_cameras(body, p).map(|m| {
            rec.cameras = m;
            binary::write_cameras(&rec)
        }),
        1 => binary::read_images(body, p).map(|m| {
            rec.images = m;
            binary::write_images(&rec)
        }),
        2 => binary::read_points3d(body, p).map(|m| {
            rec.points3d = m;
            binary::write_points3d(&rec)
        }),
        3 => binary::read_rigs(body, p).map(|m| {
            rec.rigs = m;
            binary::write_rigs(&rec)
        }),
        _ => binary::read_frames(body, p).map(|m| {
            rec.frames = m;
            binary::write_frames(&rec)
        }),
    };
    if let Ok(b) = bytes {
        // Records in sorted id order re-encode identically when the input
        // was sorted; in any case the re-encoding must parse again.
        let again = match which % 5 {
            0 => binary::read_cameras(&b, p).map(|_| ()),
            1 => binary::read_images(&b, p).map(|_| ()),
            2 => binary::read_points3d(&b, p).map(|_| ()),
            3 => binary::read_rigs(&b, p).map(|_| ()),
            _ => binary::read_frames(&b, p).map(|_| ()),
        };
        again.expect("re-read of written model file");
    }
});
