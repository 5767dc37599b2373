//! Voxel-grid down-sampling.
//!
//! Space is cut into cubes of side [`VoxelOptions::size`] aligned on the
//! minimum corner of the cloud's bounding box; every occupied voxel becomes
//! one output point:
//!
//! * position: the centroid of its points;
//! * colours and alpha: the mean;
//! * normals: the mean, renormalised to unit length (the first point's
//!   normal when they cancel out);
//! * integer properties (labels, classes): the **mode** (most frequent
//!   value, ties → smallest value); floating-point properties: the **mean**.
//!
//! Output points are ordered by the smallest input index of their voxel, so
//! the result is deterministic and roughly follows the input order.
//! [`Voxelized::voxel_of`] maps every input point to its output point.

use rayon::prelude::*;

use super::{check_cloud, Length, StepReport, MIN_POINTS, SPACING_SAMPLES};
use crate::cloud::{PointCloud, Property, PropertyValues};
use crate::error::{Error, Result};
use crate::spatial::SpatialIndex;
use nalgebra::{Point3, Vector3};

/// Options of voxel down-sampling.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VoxelOptions {
    /// Voxel edge length. Default `Auto(2.0)` (2 × median spacing, which
    /// roughly quarters a surface cloud).
    pub size: Length,
}

impl Default for VoxelOptions {
    fn default() -> Self {
        VoxelOptions {
            size: Length::Auto(2.0),
        }
    }
}

impl VoxelOptions {
    /// Checks the options.
    pub fn validate(&self) -> Result<()> {
        self.size.validate("voxel.size", false)
    }
}

/// Result of [`voxel_downsample`].
#[derive(Debug, Clone, PartialEq)]
pub struct Voxelized {
    /// One point per occupied voxel.
    pub cloud: PointCloud,
    /// Output point of every input point ([`Voxelized::DROPPED`] for input
    /// points with non-finite coordinates).
    pub voxel_of: Vec<u32>,
    /// Smallest input index of every output point's voxel.
    pub first: Vec<usize>,
    /// Number of input points in every output point's voxel.
    pub counts: Vec<u32>,
    /// Voxel edge length used, in model units.
    pub size: f64,
    /// What was done.
    pub report: StepReport,
}

impl Voxelized {
    /// `voxel_of` value of dropped (non-finite) input points.
    pub const DROPPED: u32 = u32::MAX;
}

/// Largest number of voxels along one axis (keys pack 3 × 42 bits into a
/// `u128`).
const MAX_CELLS: f64 = (1u64 << 42) as f64;

/// Down-samples `cloud` on a voxel grid (see the [module docs](self)).
/// `spacing` (median nearest-neighbour spacing) resolves an `Auto` size; it
/// is computed when `None` and needed.
pub fn voxel_downsample(
    cloud: &PointCloud,
    opts: &VoxelOptions,
    spacing: Option<f64>,
) -> Result<Voxelized> {
    opts.validate()?;
    check_cloud(cloud)?;
    let size = match (opts.size, spacing) {
        (Length::Absolute(v), _) => v,
        (Length::Auto(m), Some(s)) => m * s,
        (Length::Auto(m), None) => {
            let idx = SpatialIndex::new(&cloud.positions);
            let s = idx.spacing_stats_sampled(SPACING_SAMPLES);
            if idx.distinct_len() < MIN_POINTS || s.median.is_nan() || s.median <= 0.0 {
                return Err(Error::InvalidInput(format!(
                    "cannot infer an automatic voxel size: need at least {MIN_POINTS} distinct \
                     finite points, got {}",
                    idx.distinct_len()
                )));
            }
            m * s.median
        }
    };
    if !(size > 0.0 && size.is_finite()) {
        return Err(Error::option(
            "voxel.size",
            format!("resolved to {size}, must be positive"),
        ));
    }
    let pts = &cloud.positions;
    let finite = |p: &Point3<f64>| p.iter().all(|c| c.is_finite());
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in pts.iter().filter(|p| finite(p)) {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    if lo[0] > hi[0] {
        return Err(Error::InvalidInput(
            "no point has finite coordinates".into(),
        ));
    }
    for k in 0..3 {
        if (hi[k] - lo[k]) / size >= MAX_CELLS {
            return Err(Error::option(
                "voxel.size",
                format!(
                    "{size} is too small for the cloud's extent {} (more than 2^42 voxels per axis)",
                    hi[k] - lo[k]
                ),
            ));
        }
    }
    let key = |p: &Point3<f64>| -> u128 {
        let mut key = 0u128;
        for k in 0..3 {
            let c = ((p[k] - lo[k]) / size).floor().max(0.0) as u128;
            key |= c << (42 * k);
        }
        key
    };
    let mut order: Vec<(u128, u32)> = pts
        .par_iter()
        .enumerate()
        .filter(|(_, p)| finite(p))
        .map(|(i, p)| (key(p), i as u32))
        .collect();
    order.par_sort_unstable();
    // Groups of equal keys; each group's members are ascending.
    let mut groups: Vec<(usize, usize)> = Vec::new();
    let mut s = 0;
    for j in 1..=order.len() {
        if j == order.len() || order[j].0 != order[s].0 {
            groups.push((s, j));
            s = j;
        }
    }
    groups.par_sort_unstable_by_key(|&(s, _)| order[s].1);
    let members = |g: &(usize, usize)| order[g.0..g.1].iter().map(|&(_, i)| i as usize);

    let mut voxel_of = vec![Voxelized::DROPPED; pts.len()];
    for (v, g) in groups.iter().enumerate() {
        for i in members(g) {
            voxel_of[i] = v as u32;
        }
    }
    let positions: Vec<Point3<f64>> = groups
        .par_iter()
        .map(|g| {
            let first = pts[order[g.0].1 as usize];
            let n = (g.1 - g.0) as f64;
            let sum = members(g).fold(Vector3::zeros(), |a, i| a + (pts[i] - first));
            first + sum / n
        })
        .collect();
    let normals = cloud.normals.as_ref().map(|nv| {
        groups
            .par_iter()
            .map(|g| {
                let sum = members(g).fold(Vector3::zeros(), |a, i| a + nv[i]);
                sum.try_normalize(1e-12)
                    .unwrap_or(nv[order[g.0].1 as usize])
            })
            .collect()
    });
    let colors = cloud.colors.as_ref().map(|cv| {
        groups
            .par_iter()
            .map(|g| {
                let mut s = [0.0f64; 3];
                for i in members(g) {
                    for k in 0..3 {
                        s[k] += cv[i][k] as f64;
                    }
                }
                let n = (g.1 - g.0) as f64;
                [(s[0] / n) as f32, (s[1] / n) as f32, (s[2] / n) as f32]
            })
            .collect()
    });
    let alpha = cloud.alpha.as_ref().map(|av| {
        groups
            .par_iter()
            .map(|g| (members(g).map(|i| av[i] as f64).sum::<f64>() / (g.1 - g.0) as f64) as f32)
            .collect()
    });
    let properties = cloud
        .properties
        .iter()
        .map(|p| {
            let vals: Vec<f64> = match p.values.to_i64() {
                Some(iv) => groups
                    .par_iter()
                    .map(|g| {
                        let mut v: Vec<i64> = members(g).map(|i| iv[i]).collect();
                        v.sort_unstable();
                        let (mut best, mut best_n) = (v[0], 0usize);
                        let mut s = 0;
                        for j in 1..=v.len() {
                            if j == v.len() || v[j] != v[s] {
                                if j - s > best_n {
                                    best = v[s];
                                    best_n = j - s;
                                }
                                s = j;
                            }
                        }
                        best as f64
                    })
                    .collect(),
                None => groups
                    .par_iter()
                    .map(|g| {
                        members(g).map(|i| p.values.get_f64(i)).sum::<f64>() / (g.1 - g.0) as f64
                    })
                    .collect(),
            };
            let mut values: PropertyValues = p.values.select(&[]);
            values.extend_from_f64(&vals);
            Property {
                name: p.name.clone(),
                values,
            }
        })
        .collect();
    let first: Vec<usize> = groups.iter().map(|g| order[g.0].1 as usize).collect();
    let counts: Vec<u32> = groups.iter().map(|g| (g.1 - g.0) as u32).collect();
    let out = PointCloud {
        positions,
        normals,
        colors,
        alpha,
        color_depth: cloud.color_depth,
        properties,
    };
    let mut report = StepReport::new("voxel_downsample", cloud.len());
    report.kept = out.len();
    report.removed = cloud.len() - out.len();
    report.param("voxel_size", size);
    let dropped = pts.len() - order.len();
    report.note(format!(
        "{} points merged into {} voxels of size {size:.6}{}",
        order.len(),
        out.len(),
        if dropped > 0 {
            format!("; {dropped} non-finite point(s) dropped")
        } else {
            String::new()
        }
    ));
    Ok(Voxelized {
        cloud: out,
        voxel_of,
        first,
        counts,
        size,
        report,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centroids_attributes_and_mapping() {
        let mut c = PointCloud::from_positions(vec![
            Point3::new(0.1, 0.1, 0.1),
            Point3::new(5.0, 5.0, 5.0),
            Point3::new(0.3, 0.1, 0.1),
            Point3::new(0.2, 0.4, 0.1),
            Point3::new(f64::NAN, 0.0, 0.0),
            Point3::new(5.05, 5.0, 5.0),
        ]);
        c.colors = Some(vec![
            [0.0, 0.0, 0.0],
            [1.0, 1.0, 1.0],
            [0.3, 0.6, 0.9],
            [0.6, 0.0, 0.0],
            [0.5, 0.5, 0.5],
            [0.0, 1.0, 0.0],
        ]);
        c.normals = Some(vec![
            Vector3::z(),
            Vector3::x(),
            Vector3::z(),
            Vector3::y(),
            Vector3::z(),
            -Vector3::x(),
        ]);
        c.set_property("label", PropertyValues::U8(vec![3, 7, 2, 2, 9, 7]));
        c.set_property(
            "quality",
            PropertyValues::F32(vec![1.0, 2.0, 3.0, 5.0, 0.0, 4.0]),
        );
        let v = voxel_downsample(
            &c,
            &VoxelOptions {
                size: Length::Absolute(1.0),
            },
            None,
        )
        .unwrap();
        v.cloud.validate().unwrap();
        assert_eq!(v.cloud.len(), 2);
        assert_eq!(v.voxel_of, vec![0, 1, 0, 0, Voxelized::DROPPED, 1]);
        assert_eq!(v.first, vec![0, 1]);
        assert_eq!(v.counts, vec![3, 2]);
        assert!((v.cloud.positions[0] - Point3::new(0.2, 0.2, 0.1)).norm() < 1e-12);
        assert!((v.cloud.positions[1] - Point3::new(5.025, 5.0, 5.0)).norm() < 1e-12);
        let col = v.cloud.colors.as_ref().unwrap();
        assert!((col[0][0] - 0.3).abs() < 1e-6 && (col[0][1] - 0.2).abs() < 1e-6);
        let nrm = v.cloud.normals.as_ref().unwrap();
        assert!((nrm[0] - Vector3::new(0.0, 1.0, 2.0).normalize()).norm() < 1e-12);
        assert_eq!(
            nrm[1],
            Vector3::x(),
            "cancelling normals fall back to the first"
        );
        assert_eq!(
            v.cloud.property("label").unwrap().values,
            PropertyValues::U8(vec![2, 7])
        );
        assert_eq!(
            v.cloud.property("quality").unwrap().values,
            PropertyValues::F32(vec![3.0, 3.0])
        );
        assert_eq!(v.report.removed, 4);
    }

    #[test]
    fn auto_size_and_errors() {
        let mut pts = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                pts.push(Point3::new(i as f64 * 0.5, j as f64 * 0.5, 0.0));
            }
        }
        let c = PointCloud::from_positions(pts);
        let v = voxel_downsample(&c, &VoxelOptions::default(), None).unwrap();
        assert!((v.size - 1.0).abs() < 1e-9);
        assert_eq!(v.cloud.len(), 100);
        let same = PointCloud::from_positions(vec![Point3::new(1.0, 2.0, 3.0); 5]);
        assert!(voxel_downsample(&same, &VoxelOptions::default(), None).is_err());
        let v = voxel_downsample(
            &same,
            &VoxelOptions {
                size: Length::Absolute(0.1),
            },
            None,
        )
        .unwrap();
        assert_eq!(v.cloud.len(), 1);
        assert!(voxel_downsample(&PointCloud::default(), &VoxelOptions::default(), None).is_err());
        let tiny = VoxelOptions {
            size: Length::Absolute(1e-300),
        };
        assert!(voxel_downsample(&c, &tiny, None).is_err());
        assert!(VoxelOptions {
            size: Length::Absolute(0.0)
        }
        .validate()
        .is_err());
    }
}
