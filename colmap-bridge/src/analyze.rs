//! The statistics `colmap model_analyzer` prints.

use std::fmt::Write as _;

use crate::model::Reconstruction;

/// What `colmap model_analyzer` prints, computed as COLMAP computes it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ModelStats {
    /// Cameras.
    pub cameras: usize,
    /// Images.
    pub images: usize,
    /// Registered images (every image a model file holds is registered:
    /// COLMAP writes only those).
    pub registered_images: usize,
    /// 3D points.
    pub points: usize,
    /// Observations: keypoints of registered images with a 3D point.
    pub observations: usize,
    /// Observations per 3D point (0 without points).
    pub mean_track_length: f64,
    /// Observations per registered image (0 without images).
    pub mean_observations_per_image: f64,
    /// Mean of the points' reprojection errors in pixels, over points whose
    /// error is known (not `-1`); 0 if none.
    pub mean_reprojection_error: f64,
    /// COLMAP 4.x rigs (0 for 3.x models).
    pub rigs: usize,
    /// COLMAP 4.x frames (0 for 3.x models).
    pub frames: usize,
}

impl ModelStats {
    /// The statistics of `rec`.
    pub fn of(rec: &Reconstruction) -> ModelStats {
        let observations: usize = rec.images.values().map(|im| im.num_points3d()).sum();
        let (mut sum, mut n) = (0.0, 0usize);
        for p in rec.points3d.values() {
            if p.error != -1.0 {
                sum += p.error;
                n += 1;
            }
        }
        let ratio = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
        ModelStats {
            cameras: rec.cameras.len(),
            images: rec.images.len(),
            registered_images: rec.images.len(),
            points: rec.points3d.len(),
            observations,
            mean_track_length: ratio(observations, rec.points3d.len()),
            mean_observations_per_image: ratio(observations, rec.images.len()),
            mean_reprojection_error: if n == 0 { 0.0 } else { sum / n as f64 },
            rigs: rec.rigs.len(),
            frames: rec.frames.len(),
        }
    }

    /// The lines `colmap model_analyzer` prints (same labels, `%f`
    /// numbers).
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "Cameras: {}", self.cameras);
        let _ = writeln!(s, "Images: {}", self.images);
        let _ = writeln!(s, "Registered images: {}", self.registered_images);
        let _ = writeln!(s, "Points: {}", self.points);
        let _ = writeln!(s, "Observations: {}", self.observations);
        let _ = writeln!(s, "Mean track length: {:.6}", self.mean_track_length);
        let _ = writeln!(
            s,
            "Mean observations per image: {:.6}",
            self.mean_observations_per_image
        );
        let _ = write!(
            s,
            "Mean reprojection error: {:.6}px",
            self.mean_reprojection_error
        );
        if self.rigs + self.frames > 0 {
            let _ = write!(s, "\nRigs: {}\nFrames: {}", self.rigs, self.frames);
        }
        s
    }
}
