//! The segmentation pipeline: clean (optionally), segment with the chosen
//! method, and give every label back in the **input's point order**.
//!
//! [`segment_cloud`] is what `plantscan segment` and `plantscan demo` run,
//! and what any other front end should call:
//!
//! 1. **Input check**: the cloud's attributes are consistent, it has at
//!    least [`MIN_DISTINCT_POINTS`] distinct finite points. Points with
//!    non-finite coordinates are set aside (organ 0 in the result).
//! 2. **Cleaning** ([`crate::clean::clean`]) when
//!    [`SegmentPipelineOptions::clean`] is set (the default): ground, pot,
//!    outliers and stray components are removed.
//! 3. **Segmentation** of the cleaned cloud by the chosen [`Method`].
//! 4. **Mapping back**: every input point gets the organ and leaf id of its
//!    cleaned point ([`Cleaned::kept`], or [`Cleaned::output_of`] with voxel
//!    down-sampling); points removed by cleaning get organ 0, leaf 0. Leaf
//!    ids are renumbered `1..=n` over the leaves that still have points and
//!    every [`LeafInfo::points`] is recounted over the input points.
//!
//! # Up axis
//!
//! Priority, first match wins (reported as [`UpOrigin`]):
//! [`SegmentPipelineOptions::up`] (used by the cleaner and the segmenter);
//! the method options' own `up`; the cleaner's up axis when it comes from
//! the ground plane or from [`CleanOptions::up`] ([`UpSource::GroundPlane`],
//! [`UpSource::Override`]); otherwise the segmenter's own default (`auto`
//! estimates it from the plant's shape, the baselines assume `+z`). A
//! shape-based estimate of the cleaner is not passed on: the segmenter's
//! own estimator is the one being tuned for segmentation.
//!
//! Stipule and apex positions are in the input's coordinates (cleaning
//! never moves points; with voxel down-sampling they are voxel centroids).

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::time::Instant;

use nalgebra::Vector3;

use crate::clean::{self, CleanOptions, CleanReport, Cleaned, UpSource};
use crate::cloud::PointCloud;
use crate::error::{Error, Result};
use crate::segment::auto::{self, AutoOptions};
use crate::segment::dbscan::{self, DbscanOptions};
use crate::segment::euclidean::{self, EuclideanOptions};
use crate::segment::kmeans::{self, KmeansOptions};
use crate::segment::{LeafInfo, Segmentation, ORGAN_LEAF, ORGAN_NONE, ORGAN_STEM};

/// Fewest distinct finite point locations [`segment_cloud`] accepts
/// (the methods may need more: `auto` needs
/// [`crate::segment::auto::MIN_POINTS`]).
pub const MIN_DISTINCT_POINTS: usize = 4;

/// A segmentation method with its options.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "name", content = "options", rename_all = "lowercase")]
pub enum Method {
    /// [`crate::segment::auto`]: the default, no per-plant parameters.
    Auto(AutoOptions),
    /// [`crate::segment::euclidean`]: the seed thesis's region growing.
    Euclidean(EuclideanOptions),
    /// [`crate::segment::dbscan`]: DBSCAN baseline.
    Dbscan(DbscanOptions),
    /// [`crate::segment::kmeans`]: k-means baseline.
    Kmeans(KmeansOptions),
}

impl Default for Method {
    fn default() -> Self {
        Method::Auto(AutoOptions::default())
    }
}

impl Method {
    /// The method's name as the CLI spells it (`auto`, `euclidean`,
    /// `dbscan`, `kmeans`).
    pub fn name(&self) -> &'static str {
        match self {
            Method::Auto(_) => "auto",
            Method::Euclidean(_) => "euclidean",
            Method::Dbscan(_) => "dbscan",
            Method::Kmeans(_) => "kmeans",
        }
    }

    /// Checks the method's options.
    pub fn validate(&self) -> Result<()> {
        match self {
            Method::Auto(o) => o.validate(),
            Method::Euclidean(o) => o.validate(),
            Method::Dbscan(o) => o.validate(),
            Method::Kmeans(o) => o.validate(),
        }
    }

    /// The up axis set in the method's own options.
    pub fn up(&self) -> Option<Vector3<f64>> {
        match self {
            Method::Auto(o) => o.up,
            Method::Euclidean(o) => o.up,
            Method::Dbscan(o) => o.up,
            Method::Kmeans(o) => o.up,
        }
    }

    /// The same method with its up axis set to `up`.
    pub fn with_up(&self, up: Option<Vector3<f64>>) -> Method {
        let mut m = self.clone();
        match &mut m {
            Method::Auto(o) => o.up = up,
            Method::Euclidean(o) => o.up = up,
            Method::Dbscan(o) => o.up = up,
            Method::Kmeans(o) => o.up = up,
        }
        m
    }

    /// Runs the method on `cloud` (labels in `cloud`'s order).
    pub fn run(&self, cloud: &PointCloud) -> Result<Segmentation> {
        match self {
            Method::Auto(o) => auto::segment(cloud, o),
            Method::Euclidean(o) => euclidean::segment(&cloud.positions, o),
            Method::Dbscan(o) => dbscan::segment(&cloud.positions, o),
            Method::Kmeans(o) => kmeans::segment(&cloud.positions, o),
        }
    }
}

/// Options of [`segment_cloud`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SegmentPipelineOptions {
    /// Cleaning before segmentation; `None` = segment the cloud as it is.
    /// Default: [`CleanOptions::default`].
    pub clean: Option<CleanOptions>,
    /// The segmentation method. Default: `auto` with its defaults.
    pub method: Method,
    /// Known up direction of the plant (any length); used by the cleaner
    /// and the segmenter, overriding theirs. Default `None` (see the
    /// [module docs](self#up-axis)).
    pub up: Option<Vector3<f64>>,
}

impl Default for SegmentPipelineOptions {
    fn default() -> Self {
        SegmentPipelineOptions {
            clean: Some(CleanOptions::default()),
            method: Method::default(),
            up: None,
        }
    }
}

impl SegmentPipelineOptions {
    /// Checks every option.
    pub fn validate(&self) -> Result<()> {
        if let Some(u) = &self.up {
            if !(u.iter().all(|c| c.is_finite()) && u.norm() > 0.0) {
                return Err(Error::option(
                    "up",
                    format!("must be a finite non-zero vector, got {u:?}"),
                ));
            }
        }
        if let Some(c) = &self.clean {
            c.validate()?;
        }
        self.method.validate()
    }
}

/// Where the up axis given to the segmenter comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum UpOrigin {
    /// [`SegmentPipelineOptions::up`].
    Given,
    /// The method options' own `up`.
    MethodOptions,
    /// The cleaner's ground plane normal.
    GroundPlane,
    /// [`CleanOptions::up`], as reported by the cleaner.
    CleanOptions,
    /// The segmenter's own choice: `auto` estimates it from the plant's
    /// shape, the baselines assume `+z`.
    Segmenter,
}

/// Point counts of a [`PipelineResult`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct PointCounts {
    /// Points in the input.
    pub input: usize,
    /// Input points with NaN or infinite coordinates (organ 0).
    pub non_finite: usize,
    /// Points given to the segmenter (after cleaning; without cleaning,
    /// the finite input points; with voxel down-sampling, voxels).
    pub segmented: usize,
    /// Input points removed by cleaning (organ 0).
    pub removed_by_cleaning: usize,
    /// Input points labelled stem.
    pub stem: usize,
    /// Input points labelled leaf.
    pub leaf: usize,
    /// Input points given to the segmenter that it left unlabelled
    /// (organ 0: its noise).
    pub noise: usize,
}

/// The result of [`segment_cloud`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PipelineResult {
    /// One organ code and leaf id per **input** point, in input order;
    /// leaf ids `1..=n`, [`LeafInfo`] counts over input points, stipule and
    /// apex in input coordinates. `parameters`, `timings` and `notes` are
    /// the method's (pipeline notes first).
    pub segmentation: Segmentation,
    /// What cleaning did (`None` without cleaning).
    pub clean_report: Option<CleanReport>,
    /// The unit up axis given to the segmenter; when the segmenter chose
    /// its own ([`UpOrigin::Segmenter`]), the axis it reports using
    /// (`up_x/up_y/up_z` parameters), else `+z` for the baselines.
    pub up: Option<Vector3<f64>>,
    /// Where `up` comes from.
    pub up_origin: UpOrigin,
    /// Point counts.
    pub counts: PointCounts,
    /// Per input point: whether it was given to the segmenter (finite and,
    /// with cleaning, kept by it — with voxel down-sampling, in a kept
    /// voxel).
    #[serde(skip)]
    pub segmented_mask: Vec<bool>,
    /// Wall time of each stage (`check`, `clean`, `segment`, `map`,
    /// `total`), seconds.
    pub timings: BTreeMap<String, f64>,
}

/// Checks a cloud: consistent attributes, non-empty, enough distinct finite
/// points. Returns the number of finite points.
fn check_input(cloud: &PointCloud) -> Result<usize> {
    cloud.validate()?;
    if cloud.is_empty() {
        return Err(Error::InvalidInput(
            "cannot segment an empty point cloud".into(),
        ));
    }
    let mut distinct: Vec<[u64; 3]> = Vec::with_capacity(MIN_DISTINCT_POINTS);
    let mut finite = 0usize;
    for p in &cloud.positions {
        if !p.iter().all(|c| c.is_finite()) {
            continue;
        }
        finite += 1;
        if distinct.len() < MIN_DISTINCT_POINTS {
            // +0.0 and -0.0 are the same location.
            let key = [p.x + 0.0, p.y + 0.0, p.z + 0.0].map(f64::to_bits);
            if !distinct.contains(&key) {
                distinct.push(key);
            }
        }
    }
    if finite == 0 {
        return Err(Error::InvalidInput(format!(
            "cannot segment: none of the {} points has finite coordinates",
            cloud.len()
        )));
    }
    if distinct.len() < MIN_DISTINCT_POINTS {
        return Err(Error::InvalidInput(format!(
            "cannot segment: need at least {MIN_DISTINCT_POINTS} distinct points, got {} \
             ({} finite points{})",
            distinct.len(),
            finite,
            if distinct.len() == 1 && finite > 1 {
                ", all at the same location"
            } else {
                ""
            }
        )));
    }
    Ok(finite)
}

/// Cleans (optionally) and segments `cloud`, labels in input order (see
/// the [module docs](self)).
///
/// Errors: invalid options ([`Error::InvalidOption`]); an empty cloud, one
/// with fewer than [`MIN_DISTINCT_POINTS`] distinct finite points, one with
/// no plant above its ground, or one the method cannot work on
/// ([`Error::InvalidInput`]).
pub fn segment_cloud(cloud: &PointCloud, opts: &SegmentPipelineOptions) -> Result<PipelineResult> {
    let t_all = Instant::now();
    opts.validate()?;
    let mut timings = BTreeMap::new();
    let mut notes = Vec::new();
    let n_in = cloud.len();
    let t = Instant::now();
    let n_finite = check_input(cloud)?;
    // Non-finite points are set aside; `work` holds the finite ones and
    // `work_index[j]` is the input index of its point j.
    let (work, work_index): (Cow<PointCloud>, Option<Vec<usize>>) = if n_finite == n_in {
        (Cow::Borrowed(cloud), None)
    } else {
        let idx: Vec<usize> = (0..n_in)
            .filter(|&i| cloud.positions[i].iter().all(|c| c.is_finite()))
            .collect();
        notes.push(format!(
            "{} point(s) with NaN or infinite coordinates were not segmented (organ 0)",
            n_in - n_finite
        ));
        (Cow::Owned(cloud.select(&idx)), Some(idx))
    };
    timings.insert("check".into(), t.elapsed().as_secs_f64());

    // Cleaning.
    let t = Instant::now();
    let cleaned: Option<Cleaned> = match &opts.clean {
        None => None,
        Some(c) => {
            let mut c = *c;
            if opts.up.is_some() {
                c.up = opts.up;
            }
            Some(clean::clean(&work, &c)?)
        }
    };
    timings.insert("clean".into(), t.elapsed().as_secs_f64());

    // Up axis for the segmenter.
    let (seg_up, up_origin) = if let Some(u) = opts.up {
        (Some(u.normalize()), UpOrigin::Given)
    } else if let Some(u) = opts.method.up() {
        (Some(u.normalize()), UpOrigin::MethodOptions)
    } else {
        match cleaned.as_ref().map(|c| (&c.report.up, c.report.up_source)) {
            Some((u, UpSource::GroundPlane)) => (Some(*u), UpOrigin::GroundPlane),
            Some((u, UpSource::Override)) => (Some(*u), UpOrigin::CleanOptions),
            Some((_, src)) => {
                notes.push(format!(
                    "the cleaner's up axis ({src:?}) is not passed on: the segmenter chooses its own"
                ));
                (None, UpOrigin::Segmenter)
            }
            None => (None, UpOrigin::Segmenter),
        }
    };
    let method = opts.method.with_up(seg_up);

    // Segmentation.
    let t = Instant::now();
    let seg_cloud: &PointCloud = cleaned.as_ref().map_or(&*work, |c| &c.cloud);
    let seg = method.run(seg_cloud)?;
    timings.insert("segment".into(), t.elapsed().as_secs_f64());
    if seg.organ.len() != seg_cloud.len() || seg.leaf.len() != seg_cloud.len() {
        return Err(Error::InvalidInput(format!(
            "{} segmentation returned {} labels for {} points",
            method.name(),
            seg.organ.len(),
            seg_cloud.len()
        )));
    }
    let up = seg_up.or_else(|| {
        let p = |k: &str| seg.parameters.get(k).copied();
        match (p("up_x"), p("up_y"), p("up_z")) {
            (Some(x), Some(y), Some(z)) => Some(Vector3::new(x, y, z)),
            _ if method.name() != "auto" => Some(Vector3::z()),
            _ => None,
        }
    });

    // Back to the input order.
    let t = Instant::now();
    let n_work = work.len();
    let mut organ_w = vec![ORGAN_NONE; n_work];
    let mut leaf_w = vec![0u32; n_work];
    match &cleaned {
        None => {
            organ_w.copy_from_slice(&seg.organ);
            leaf_w.copy_from_slice(&seg.leaf);
        }
        Some(c) => match &c.output_of {
            Some(out_of) => {
                for (i, &o) in out_of.iter().enumerate() {
                    if o != u32::MAX {
                        organ_w[i] = seg.organ[o as usize];
                        leaf_w[i] = seg.leaf[o as usize];
                    }
                }
            }
            None => {
                for (o, &i) in c.kept.iter().enumerate() {
                    organ_w[i] = seg.organ[o];
                    leaf_w[i] = seg.leaf[o];
                }
            }
        },
    }
    let mask_w: Vec<bool> = match &cleaned {
        None => vec![true; n_work],
        Some(c) => match &c.output_of {
            Some(out_of) => out_of.iter().map(|&o| o != u32::MAX).collect(),
            None => {
                let mut m = vec![false; n_work];
                c.kept.iter().for_each(|&i| m[i] = true);
                m
            }
        },
    };
    let (mut organ, mut leaf, segmented_mask) = match &work_index {
        None => (organ_w, leaf_w, mask_w),
        Some(idx) => {
            let mut organ = vec![ORGAN_NONE; n_in];
            let mut leaf = vec![0u32; n_in];
            let mut mask = vec![false; n_in];
            for (j, &i) in idx.iter().enumerate() {
                organ[i] = organ_w[j];
                leaf[i] = leaf_w[j];
                mask[i] = mask_w[j];
            }
            (organ, leaf, mask)
        }
    };
    let leaves = renumber(&mut organ, &mut leaf, &seg.leaves, &mut notes);
    timings.insert("map".into(), t.elapsed().as_secs_f64());

    let stem = organ.iter().filter(|&&o| o == ORGAN_STEM).count();
    let leaf_pts = organ.iter().filter(|&&o| o == ORGAN_LEAF).count();
    let segmented = seg_cloud.len();
    let noise = organ
        .iter()
        .zip(&segmented_mask)
        .filter(|&(&o, &m)| m && o == ORGAN_NONE)
        .count();
    let counts = PointCounts {
        input: n_in,
        non_finite: n_in - n_finite,
        segmented,
        removed_by_cleaning: n_finite - segmented_mask.iter().filter(|&&m| m).count(),
        stem,
        leaf: leaf_pts,
        noise,
    };
    notes.extend(seg.notes.iter().cloned());
    timings.insert("total".into(), t_all.elapsed().as_secs_f64());
    Ok(PipelineResult {
        segmentation: Segmentation {
            method: seg.method.clone(),
            organ,
            leaf,
            leaves,
            parameters: seg.parameters.clone(),
            timings: seg.timings.clone(),
            notes,
        },
        clean_report: cleaned.map(|c| c.report),
        up,
        up_origin,
        counts,
        segmented_mask,
        timings,
    })
}

/// Makes the labels follow the output contract: leaf ids only on leaf
/// points, ids `1..=n` over the leaves that have points (in the method's
/// id order), one [`LeafInfo`] per id with its input point count.
fn renumber(
    organ: &mut [u8],
    leaf: &mut [u32],
    infos: &[LeafInfo],
    notes: &mut Vec<String>,
) -> Vec<LeafInfo> {
    let mut counts: BTreeMap<u32, usize> = BTreeMap::new();
    let mut unnamed = 0usize;
    for (o, l) in organ.iter_mut().zip(leaf.iter_mut()) {
        if *o != ORGAN_LEAF {
            *l = 0;
        } else if *l == 0 {
            *o = ORGAN_NONE;
            unnamed += 1;
        } else {
            *counts.entry(*l).or_default() += 1;
        }
    }
    if unnamed > 0 {
        notes.push(format!(
            "{unnamed} leaf point(s) without a leaf id set to organ 0"
        ));
    }
    let new_id: BTreeMap<u32, u32> = counts
        .keys()
        .enumerate()
        .map(|(k, &old)| (old, k as u32 + 1))
        .collect();
    if new_id.iter().any(|(a, b)| a != b) {
        notes.push("leaf ids renumbered 1..=n over the leaves with points".into());
        for l in leaf.iter_mut() {
            if *l > 0 {
                *l = new_id[l];
            }
        }
    }
    counts
        .iter()
        .map(|(&old, &points)| {
            let info = infos.iter().find(|i| i.id == old);
            LeafInfo {
                id: new_id[&old],
                points,
                stipule: info.and_then(|i| i.stipule),
                apex: info.and_then(|i| i.apex),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clean::scene::{build_scene, SceneLabel, SceneOptions};
    use crate::clean::Length;
    use crate::clean::VoxelOptions;
    use crate::metrics::adjusted_rand_index;
    use crate::synth::{self, Species, SynthOptions, SynthPlant};
    use nalgebra::Point3;

    fn plant(species: Species, points: usize, ground: bool, outliers: f64) -> SynthPlant {
        let mut o = SynthOptions::preset(species, 0.6).with_seed(5);
        o.target_points = Some(points);
        o.ground = ground;
        o.outliers = outliers;
        synth::generate(&o).unwrap()
    }

    /// The output contract: lengths, ids `1..=n`, counts, leaf ⇔ id.
    fn check_contract(r: &PipelineResult, n: usize) {
        let s = &r.segmentation;
        assert_eq!((s.organ.len(), s.leaf.len()), (n, n));
        for (k, l) in s.leaves.iter().enumerate() {
            assert_eq!(l.id as usize, k + 1);
            let c = s.leaf.iter().filter(|&&x| x == l.id).count();
            assert_eq!(c, l.points, "leaf {}", l.id);
            assert!(l.points > 0);
        }
        for i in 0..n {
            assert_eq!(s.leaf[i] > 0, s.organ[i] == ORGAN_LEAF, "point {i}");
            assert!(s.leaf[i] as usize <= s.leaves.len());
            assert!(s.organ[i] <= ORGAN_LEAF);
        }
        let c = &r.counts;
        assert_eq!(c.input, n);
        assert_eq!(c.stem, s.organ.iter().filter(|&&o| o == ORGAN_STEM).count());
        assert_eq!(c.leaf, s.organ.iter().filter(|&&o| o == ORGAN_LEAF).count());
        assert_eq!(
            c.input,
            c.non_finite + c.removed_by_cleaning + c.stem + c.leaf + c.noise
        );
        assert_eq!(r.segmented_mask.len(), n);
        for i in 0..n {
            if !r.segmented_mask[i] {
                assert_eq!(s.organ[i], ORGAN_NONE);
            }
        }
    }

    /// ARI over the plant points (truth: leaf id on blades, 0 on the stem;
    /// prediction: leaf id, 0 for stem, -1 unlabelled).
    fn plant_ari(p: &SynthPlant, s: &Segmentation) -> f64 {
        let (mut t, mut q) = (Vec::new(), Vec::new());
        for i in 0..p.organ.len() {
            if matches!(p.organ[i], 1 | 2) {
                t.push(if p.organ[i] == 2 { p.leaf[i] as i64 } else { 0 });
                q.push(match s.organ[i] {
                    ORGAN_LEAF => s.leaf[i] as i64,
                    ORGAN_STEM => 0,
                    _ => -1,
                });
            }
        }
        adjusted_rand_index(&t, &q)
    }

    #[test]
    fn ground_and_outliers_end_up_organ_0_in_input_order() {
        let p = plant(Species::Tomato, 30_000, true, 0.02);
        let r = segment_cloud(&p.cloud, &SegmentPipelineOptions::default()).unwrap();
        check_contract(&r, p.cloud.len());
        let s = &r.segmentation;
        assert_eq!(s.method, "auto");
        let frac0 = |label: u8| {
            let idx = p.organ_indices(label);
            idx.iter().filter(|&&i| s.organ[i] == ORGAN_NONE).count() as f64 / idx.len() as f64
        };
        let (g, o) = (frac0(0), frac0(3));
        assert!(g > 0.99, "ground points labelled organ 0: {g}");
        assert!(o > 0.9, "outliers labelled organ 0: {o}");
        assert_eq!(r.up_origin, UpOrigin::GroundPlane);
        assert!(r.up.unwrap().dot(&p.truth.frame.up) > 0.99);
        assert!(r.clean_report.is_some() && r.counts.removed_by_cleaning > 0);
        // The labels follow the (shuffled) input order: a scrambled mapping
        // would give an ARI near 0.
        let ari = plant_ari(&p, s);
        eprintln!(
            "ground {g:.4} outliers {o:.4} ARI {ari:.3} leaves {} / {}",
            s.leaf_count(),
            p.truth.leaf_count
        );
        assert!(ari > 0.6, "ARI {ari}");
        assert!(s.leaf_count() > 0 && r.counts.stem > 0);
        // Stipule/apex in the input frame: near the leaf's own points.
        let bb = p.cloud.bounding_box().unwrap();
        for l in &s.leaves {
            for q in [l.stipule, l.apex].into_iter().flatten() {
                assert!((0..3).all(|k| q[k] >= bb.0[k] - 1.0 && q[k] <= bb.1[k] + 1.0));
            }
        }
    }

    #[test]
    fn without_cleaning_the_labels_are_the_methods() {
        let p = plant(Species::Chilli, 20_000, false, 0.0);
        let m = Method::Euclidean(EuclideanOptions::default());
        let opts = SegmentPipelineOptions {
            clean: None,
            method: m.clone(),
            up: None,
        };
        let r = segment_cloud(&p.cloud, &opts).unwrap();
        check_contract(&r, p.cloud.len());
        let direct = m.run(&p.cloud).unwrap();
        assert_eq!(r.segmentation.organ, direct.organ);
        assert_eq!(r.segmentation.leaf, direct.leaf);
        assert_eq!(r.segmentation.leaves, direct.leaves);
        assert_eq!(r.up_origin, UpOrigin::Segmenter);
        assert_eq!(r.up, Some(Vector3::z()));
        assert!(r.clean_report.is_none());
        assert_eq!(r.counts.removed_by_cleaning, 0);
        assert!(r.segmentation.parameters.contains_key("radius"));
    }

    #[test]
    fn every_method_and_voxel_cleaning() {
        let p = plant(Species::Maize, 20_000, true, 0.01);
        for m in [
            Method::Auto(AutoOptions::default()),
            Method::Euclidean(EuclideanOptions::default()),
            Method::Dbscan(DbscanOptions::default()),
            Method::Kmeans(KmeansOptions::default()),
        ] {
            let opts = SegmentPipelineOptions {
                method: m.clone(),
                ..Default::default()
            };
            let r = segment_cloud(&p.cloud, &opts).unwrap();
            check_contract(&r, p.cloud.len());
            assert_eq!(r.segmentation.method, m.name());
        }
        // Voxel down-sampling: every input point of a kept voxel is labelled.
        let c = CleanOptions {
            voxel: Some(VoxelOptions {
                size: Length::Auto(2.0),
            }),
            ..Default::default()
        };
        let opts = SegmentPipelineOptions {
            clean: Some(c),
            ..Default::default()
        };
        let r = segment_cloud(&p.cloud, &opts).unwrap();
        check_contract(&r, p.cloud.len());
        assert!(r.counts.segmented < r.counts.stem + r.counts.leaf);
        let ari = plant_ari(&p, &r.segmentation);
        eprintln!("voxel ARI {ari:.3}");
        assert!(ari > 0.5, "ARI with voxel cleaning {ari}");
    }

    #[test]
    fn non_finite_rows_are_organ_0_and_change_nothing_else() {
        let p = plant(Species::Tomato, 20_000, true, 0.0);
        let cloud = &p.cloud;
        // Non-finite rows inserted before input points 0, 17, 5000 and the last.
        let bad = [0usize, 17, 5000, cloud.len() - 1];
        let mut rows = Vec::new();
        for i in 0..cloud.len() {
            if bad.contains(&i) {
                rows.push(None);
            }
            rows.push(Some(i));
        }
        let idx: Vec<usize> = rows.iter().map(|r| r.unwrap_or(0)).collect();
        let mut with_nan = cloud.select(&idx);
        for (k, r) in rows.iter().enumerate() {
            if r.is_none() {
                with_nan.positions[k] = Point3::new(f64::NAN, 0.0, f64::INFINITY);
            }
        }
        let opts = SegmentPipelineOptions::default();
        let a = segment_cloud(cloud, &opts).unwrap();
        let b = segment_cloud(&with_nan, &opts).unwrap();
        check_contract(&b, with_nan.len());
        assert_eq!(b.counts.non_finite, bad.len());
        let (sa, sb) = (&a.segmentation, &b.segmentation);
        for (k, r) in rows.iter().enumerate() {
            match r {
                None => assert_eq!((sb.organ[k], sb.leaf[k]), (ORGAN_NONE, 0)),
                Some(i) => assert_eq!((sb.organ[k], sb.leaf[k]), (sa.organ[*i], sa.leaf[*i])),
            }
        }
        assert_eq!(sa.leaves, sb.leaves);
    }

    #[test]
    fn up_axis_priority() {
        let p = plant(Species::Chilli, 15_000, false, 0.0);
        // No ground: the cleaner's shape estimate is not passed on.
        let r = segment_cloud(&p.cloud, &SegmentPipelineOptions::default()).unwrap();
        assert_eq!(r.up_origin, UpOrigin::Segmenter);
        assert!(r.up.is_some(), "auto reports the axis it estimated");
        // A given axis is used by both.
        let up = Vector3::new(0.0, 0.0, 2.0);
        let opts = SegmentPipelineOptions {
            up: Some(up),
            ..Default::default()
        };
        let r = segment_cloud(&p.cloud, &opts).unwrap();
        assert_eq!((r.up_origin, r.up), (UpOrigin::Given, Some(Vector3::z())));
        let c = r.clean_report.unwrap();
        assert_eq!(c.up_source, UpSource::Override);
        // The cleaner's override is passed on.
        let c = CleanOptions {
            up: Some(Vector3::new(0.0, 0.0, 1.0)),
            ..Default::default()
        };
        let opts = SegmentPipelineOptions {
            clean: Some(c),
            method: Method::Dbscan(DbscanOptions::default()),
            up: None,
        };
        let r = segment_cloud(&p.cloud, &opts).unwrap();
        assert_eq!(r.up_origin, UpOrigin::CleanOptions);
    }

    #[test]
    fn degenerate_inputs_are_clear_errors() {
        let opts = SegmentPipelineOptions::default();
        let no_clean = SegmentPipelineOptions {
            clean: None,
            method: Method::Euclidean(EuclideanOptions::default()),
            up: None,
        };
        let msg = |c: &PointCloud, o: &SegmentPipelineOptions| match segment_cloud(c, o) {
            Err(Error::InvalidInput(m)) => m,
            other => panic!("expected InvalidInput, got {:?}", other.map(|r| r.counts)),
        };
        for o in [&opts, &no_clean] {
            assert!(msg(&PointCloud::default(), o).contains("empty"));
            let one = PointCloud::from_positions(vec![Point3::new(1.0, 2.0, 3.0)]);
            assert!(msg(&one, o).contains("distinct"));
            let same = PointCloud::from_positions(vec![Point3::new(1.0, 2.0, 3.0); 500]);
            assert!(msg(&same, o).contains("same location"));
            let nan = PointCloud::from_positions(vec![Point3::new(f64::NAN, 0.0, 0.0); 50]);
            assert!(msg(&nan, o).contains("finite"));
        }
        // Ground only (coloured scene without its plant): no plant above it.
        let sc = build_scene(&SceneOptions {
            points: 30_000,
            pot: false,
            outlier_fraction: 0.0,
            ..Default::default()
        });
        let idx: Vec<usize> = (0..sc.cloud.len())
            .filter(|&i| sc.labels[i] == SceneLabel::Ground)
            .collect();
        assert!(msg(&sc.cloud.select(&idx), &opts).contains("no plant"));
        // A flat plane without colours.
        let plane: Vec<Point3<f64>> = (0..10_000)
            .map(|i| Point3::new((i % 100) as f64 * 0.01, (i / 100) as f64 * 0.01, 0.0))
            .collect();
        let _ = msg(&PointCloud::from_positions(plane.clone()), &opts);
        // Tiny and degenerate clouds never panic, whatever the method.
        for m in [
            Method::Auto(AutoOptions::default()),
            Method::Euclidean(EuclideanOptions::default()),
            Method::Dbscan(DbscanOptions::default()),
            Method::Kmeans(KmeansOptions::default()),
        ] {
            for pts in [plane[..5].to_vec(), plane[..100].to_vec(), plane.clone()] {
                for clean in [None, Some(CleanOptions::default())] {
                    let o = SegmentPipelineOptions {
                        clean,
                        method: m.clone(),
                        up: None,
                    };
                    if let Ok(r) = segment_cloud(&PointCloud::from_positions(pts.clone()), &o) {
                        check_contract(&r, pts.len());
                    }
                }
            }
        }
    }

    #[test]
    fn bad_options_and_serialisation() {
        let p = PointCloud::from_positions(vec![Point3::origin(); 10]);
        let bad_up = SegmentPipelineOptions {
            up: Some(Vector3::zeros()),
            ..Default::default()
        };
        assert!(matches!(
            segment_cloud(&p, &bad_up),
            Err(Error::InvalidOption { name: "up", .. })
        ));
        let bad_radius = SegmentPipelineOptions {
            method: Method::Euclidean(EuclideanOptions::with_radius(-1.0)),
            ..Default::default()
        };
        assert!(matches!(
            segment_cloud(&p, &bad_radius),
            Err(Error::InvalidOption { name: "radius", .. })
        ));
        let o = SegmentPipelineOptions {
            method: Method::Dbscan(DbscanOptions::new(0.5, 7)),
            ..Default::default()
        };
        let j = serde_json::to_value(&o).unwrap();
        assert_eq!(j["method"]["name"], "dbscan");
        assert_eq!(j["method"]["options"]["min_pts"], 7);
        let back: SegmentPipelineOptions = serde_json::from_value(j).unwrap();
        assert_eq!(back, o);
    }
}
