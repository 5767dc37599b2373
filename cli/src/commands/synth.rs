//! `plantscan synth`: a synthetic plant with exact ground truth.

use std::path::PathBuf;

use anyhow::{Context, Result};
use plantscan_core::synth::render::{write_rendering, RenderOptions, Renderer};
use plantscan_core::synth::{self, Species, SynthOptions};
use serde_json::json;

use crate::progress::Stage;
use crate::Global;

/// Arguments of `plantscan synth`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Writes DIR/plant.ply (the cloud with colours), DIR/truth.ply (the same points \
with int properties `organ` — 0 background, 1 stem, 2 leaf, 3 outlier — and `leaf`) and DIR/truth.json \
(exact traits; see docs/synthetic-plants.md).\n\nExamples:\n  \
plantscan synth --species maize --stage 0.8 --out maize/\n  \
plantscan synth --species lettuce --points 400000 --noise 0.05 --outliers 0.02 --out lettuce/\n  \
plantscan synth --species tomato --no-ground --random-frame --out tomato-sfm/\n  \
plantscan synth --species chilli --pot --render 36 --rings 3 --out chilli-photos/"
)]
pub struct Args {
    /// Species preset: chilli, tomato, maize, lettuce or cauliflower.
    #[arg(long, default_value = "tomato")]
    pub species: Species,
    /// Growth stage from 0 (seedling) to 1 (mature).
    #[arg(long, default_value_t = 0.6, value_parser = super::parse_unit_interval)]
    pub stage: f64,
    /// Number of leaves (default: from species and stage).
    #[arg(long)]
    pub leaves: Option<usize>,
    /// Approximate number of points (sets the density).
    #[arg(long, conflicts_with = "density")]
    pub points: Option<usize>,
    /// Surface density in points per cm².
    #[arg(long)]
    pub density: Option<f64>,
    /// Gaussian position noise, σ in cm.
    #[arg(long)]
    pub noise: Option<f64>,
    /// Number of occlusion holes cut into leaves.
    #[arg(long)]
    pub holes: Option<usize>,
    /// Fraction of extra uniform outlier points (e.g. 0.02).
    #[arg(long)]
    pub outliers: Option<f64>,
    /// Multiplier on the preset's leaf curl and fold (0 = flat leaves).
    #[arg(long)]
    pub curl: Option<f64>,
    /// Leave out the ground plane.
    #[arg(long)]
    pub no_ground: bool,
    /// Put the plant in a pot.
    #[arg(long)]
    pub pot: bool,
    /// Apply a random rotation, translation and scale (like an SfM frame).
    #[arg(long)]
    pub random_frame: bool,
    /// Random seed (same seed and options → identical output).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also render N textured images from camera rings around the plant, with
    /// exact cameras (cameras.json) and true depth and normal maps
    /// (docs/render.md).
    #[arg(long, value_name = "N")]
    pub render: Option<usize>,
    /// Rendered image width in pixels.
    #[arg(long, default_value_t = 640, requires = "render")]
    pub width: usize,
    /// Rendered image height in pixels.
    #[arg(long, default_value_t = 480, requires = "render")]
    pub height: usize,
    /// Number of camera rings (heights and distances) the images are shared over.
    #[arg(long, default_value_t = 3, requires = "render")]
    pub rings: usize,
    /// Horizontal field of view of the rendered images, degrees.
    #[arg(long, default_value_t = 50.0, requires = "render")]
    pub fov: f64,
    /// Supersampling (odd; samples per pixel along each axis).
    #[arg(long, default_value_t = 3, requires = "render")]
    pub supersample: usize,
    /// Output folder (created if missing).
    #[arg(long, short)]
    pub out: PathBuf,
}

/// Builds the generator options from the arguments.
pub fn options(a: &Args) -> SynthOptions {
    let mut o = SynthOptions::preset(a.species, a.stage);
    o.seed = a.seed;
    o.leaf_count = a.leaves.or(o.leaf_count);
    if let Some(d) = a.density {
        o.density = d;
    }
    o.target_points = a.points.or(o.target_points);
    if let Some(v) = a.noise {
        o.noise = v;
    }
    if let Some(v) = a.holes {
        o.holes = v;
    }
    if let Some(v) = a.outliers {
        o.outliers = v;
    }
    if let Some(v) = a.curl {
        o.curl = v;
    }
    if a.no_ground {
        o.ground = false;
    }
    if a.pot {
        o.pot = true;
    }
    if a.random_frame {
        o.transform = Some(synth::Similarity::random(a.seed));
    }
    o
}

/// The renderer options from the arguments (`None` without `--render`).
pub fn render_options(a: &Args) -> Option<RenderOptions> {
    a.render.map(|n| RenderOptions {
        images: n,
        rings: a.rings,
        width: a.width,
        height: a.height,
        fov_deg: a.fov,
        supersample: a.supersample,
        ..RenderOptions::default()
    })
}

/// Runs the command.
pub fn run(a: Args, g: Global) -> Result<()> {
    let opts = options(&a);
    opts.validate()?;
    let ropts = render_options(&a);
    if let Some(r) = &ropts {
        r.validate()?;
    }
    let stage = Stage::start("synthesizing", g.quiet);
    let plant = synth::generate(&opts)?;
    let gen_s = stage.done();
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create output folder {}", a.out.display()))?;
    let stage = Stage::start("writing", g.quiet);
    synth::write_plant(&a.out, &plant)?;
    let write_s = stage.done();
    let mut render_json = serde_json::Value::Null;
    if let Some(r) = &ropts {
        let stage = Stage::start("rendering", g.quiet);
        let renderer = Renderer::new(&opts, r)?;
        let rep = write_rendering(&a.out, &renderer)?;
        stage.done();
        if !g.quiet && !g.json {
            println!(
                "rendered {} images {}x{} ({} triangles) in {:.1} s → {}",
                rep.images,
                r.width,
                r.height,
                rep.triangles,
                rep.seconds,
                a.out.join("images").display()
            );
        }
        render_json = json!(rep);
    }
    let t = &plant.truth;
    if g.json {
        return super::print_json(&json!({
            "out": a.out,
            "points": plant.cloud.len(),
            "species": opts.species.to_string(),
            "leaf_count": t.leaf_count,
            "stem_height_cm": t.stem_height,
            "plant_height_cm": t.plant_height,
            "seconds": {"generate": gen_s, "write": write_s},
            "render": render_json,
        }));
    }
    if !g.quiet {
        println!(
            "{} {}: {} points, {} leaves, stem {:.2} cm, height {:.2} cm → {}",
            opts.species,
            opts.stage,
            plant.cloud.len(),
            t.leaf_count,
            t.stem_height,
            t.plant_height,
            a.out.display()
        );
    }
    Ok(())
}
