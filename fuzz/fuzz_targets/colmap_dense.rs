//! Fuzzes the COLMAP dense readers: depth/normal-map arrays
//! (`width&height&channels&` + f32) and `fused.ply.vis`, and the VisualSFM
//! `.nvm` text reader. The first byte picks the reader. Any bytes: a value
//! or a typed error, no panic, no huge allocation.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use plantscan_colmap::{dense, nvm};

fuzz_target!(|data: &[u8]| {
    let Some((&which, body)) = data.split_first() else {
        return;
    };
    let p = Path::new("fuzz");
    match which % 3 {
        0 => {
            if let Ok(a) = dense::parse_array(body, p) {
                assert_eq!(a.data.len(), a.width * a.height * a.channels);
                let b = a.to_bytes();
                assert_eq!(dense::parse_array(&b, p).expect("re-read"), a);
            }
        }
        1 => {
            if let Ok(v) = dense::parse_vis(body, p) {
                assert_eq!(dense::vis_bytes(&v), body, "vis encoding is canonical");
            }
        }
        _ => {
            if let Ok(m) = nvm::parse_nvm(&String::from_utf8_lossy(body), p) {
                let rec = m.to_reconstruction();
                rec.validate(p).expect("nvm conversion gives a consistent model");
            }
        }
    }
});
