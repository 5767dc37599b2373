//! Reading a 1,000,000-point `points3D.bin` (track length 5, ~95 MB):
//! target < 1 s (issue 6). The file is built in memory once; the bench
//! times the parse into the id-keyed map, and a full model read from disk.

use std::hint::black_box;
use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use plantscan_colmap::binary;
use plantscan_colmap::model::{Point3D, Reconstruction, TrackElement};

fn million_points() -> Reconstruction {
    let mut rec = Reconstruction::default();
    for i in 0..1_000_000u64 {
        let f = i as f64;
        rec.points3d.insert(
            i + 1,
            Point3D {
                xyz: [f.sin(), f.cos(), f * 1e-6],
                rgb: [(i % 251) as u8, (i % 241) as u8, (i % 239) as u8],
                error: 0.5 + (f * 0.37).sin() * 0.1,
                track: (0..5)
                    .map(|k| TrackElement {
                        image_id: ((i + k * 7) % 500) as u32 + 1,
                        point2d_idx: (i % 10_000) as u32,
                    })
                    .collect(),
            },
        );
    }
    rec
}

fn bench(c: &mut Criterion) {
    let bytes = binary::write_points3d(&million_points());
    let mut g = c.benchmark_group("points3d_bin_1M");
    g.sample_size(10);
    g.bench_function("parse", |b| {
        b.iter(|| {
            let m = binary::read_points3d(black_box(&bytes), Path::new("points3D.bin")).unwrap();
            assert_eq!(m.len(), 1_000_000);
            m
        })
    });
    let dir = std::env::temp_dir().join(format!("plantscan-bench-points3d-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("points3D.bin");
    std::fs::write(&path, &bytes).unwrap();
    g.bench_function("read_file_and_parse", |b| {
        b.iter(|| {
            let data = std::fs::read(&path).unwrap();
            binary::read_points3d(&data, &path).unwrap()
        })
    });
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, bench);
criterion_main!(benches);
