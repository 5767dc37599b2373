//! I/O benchmarks: reading a 1,000,000-point binary little-endian PLY
//! (`x y z` as float or double, `nx ny nz` float, `uchar` rgb and one `int`
//! property), writing it back, and reading the same cloud as binary PCD and
//! as ASCII PLY (100k points). Files are generated in a temporary directory.

use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use plantscan_core::io::{self, pcd, PlyEncoding, ReadOptions, WriteOptions};

const N: usize = 1_000_000;

/// Writes the benchmark PLY by hand, so the file does not depend on the
/// crate's writer.
fn write_bench_ply(path: &Path, n: usize, double: bool) {
    let t = if double { "double" } else { "float" };
    let mut b = format!(
        "ply\nformat binary_little_endian 1.0\ncomment benchmark\nelement vertex {n}\n\
         property {t} x\nproperty {t} y\nproperty {t} z\n\
         property float nx\nproperty float ny\nproperty float nz\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\nproperty int label\nend_header\n"
    )
    .into_bytes();
    let mut s: u64 = 1;
    let mut rnd = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    for i in 0..n {
        for _ in 0..3 {
            let v = rnd() * 100.0;
            if double {
                b.extend_from_slice(&v.to_le_bytes());
            } else {
                b.extend_from_slice(&(v as f32).to_le_bytes());
            }
        }
        for v in [0.0f32, 0.6, 0.8] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&[(i % 256) as u8, 128, 255]);
        b.extend_from_slice(&((i % 17) as i32).to_le_bytes());
    }
    std::fs::write(path, b).unwrap();
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let f32_path = dir.path().join("float.ply");
    let f64_path = dir.path().join("double.ply");
    write_bench_ply(&f32_path, N, false);
    write_bench_ply(&f64_path, N, true);
    let opts = ReadOptions::default();

    let mut g = c.benchmark_group("io_1M");
    g.sample_size(10).measurement_time(Duration::from_secs(4));
    g.bench_function("read_ply_binary_le_float_xyz", |b| {
        b.iter(|| io::read_cloud(black_box(&f32_path), &opts).unwrap())
    });
    g.bench_function("read_ply_binary_le_double_xyz", |b| {
        b.iter(|| io::read_cloud(black_box(&f64_path), &opts).unwrap())
    });

    let (cloud, _) = io::read_cloud(&f32_path, &opts).unwrap();
    let out = dir.path().join("out.ply");
    g.bench_function("write_ply_binary_le", |b| {
        b.iter(|| io::write_ply_cloud(&out, black_box(&cloud), &WriteOptions::default()).unwrap())
    });
    let pcd_path = dir.path().join("cloud.pcd");
    pcd::write_pcd(
        &pcd_path,
        &cloud,
        pcd::PcdEncoding::Binary,
        &WriteOptions::default(),
    )
    .unwrap();
    g.bench_function("read_pcd_binary", |b| {
        b.iter(|| io::read_cloud(black_box(&pcd_path), &opts).unwrap())
    });
    g.finish();

    let mut g = c.benchmark_group("io_100k");
    g.sample_size(10).measurement_time(Duration::from_secs(4));
    let small = cloud.select(&(0..100_000).collect::<Vec<_>>());
    let ascii = dir.path().join("ascii.ply");
    let wo = WriteOptions {
        encoding: PlyEncoding::Ascii,
        ..Default::default()
    };
    io::write_ply_cloud(&ascii, &small, &wo).unwrap();
    g.bench_function("read_ply_ascii", |b| {
        b.iter(|| io::read_cloud(black_box(&ascii), &opts).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
