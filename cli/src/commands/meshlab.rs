//! `plantscan meshlab install`: copies the MeshLab plugin built by
//! `meshlab-plugin/build.sh <variant>` to where a MeshLab runtime loads it
//! (`docs/meshlab.md`).

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Context, Result};
use plantscan_core::{io, Error};

use crate::exit::CliError;
use crate::Global;

/// File name of the plugin (every variant).
pub const PLUGIN_FILE: &str = "libfilter_plantscan.so";
/// Bytes every plantscan plugin holds (the Qt class name of the plugin): a
/// file at the destination without them is never replaced.
pub const PLUGIN_MARKER: &[u8] = b"FilterPlantscanPlugin";

/// Arguments of `plantscan meshlab`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Sub,
}

#[derive(Debug, clap::Subcommand)]
enum Sub {
    /// Install the built plugin where pymeshlab or a MeshLab prefix loads it.
    Install(InstallArgs),
}

/// MeshLab runtimes the plugin is built for (`meshlab-plugin/build.sh`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Variant {
    /// PyPI pymeshlab 2025.7.post1 (MeshLab 2025.07, double).
    Pymeshlab,
    /// Debian 12's meshlab / meshlabserver 2020.09 (float).
    Meshlab2020,
    /// The MeshLab 2025.07 desktop app (float).
    Gui,
}

impl Variant {
    fn name(self) -> &'static str {
        match self {
            Variant::Pymeshlab => "pymeshlab",
            Variant::Meshlab2020 => "meshlab2020",
            Variant::Gui => "gui",
        }
    }
}

/// Arguments of `plantscan meshlab install`.
#[derive(Debug, clap::Args)]
#[command(
    group(clap::ArgGroup::new("dest").required(true).args(["pymeshlab", "prefix"])),
    after_help = "Destinations:\n  \
--pymeshlab      PYMESHLAB/lib/plugins/ of the pymeshlab that `python3 -c 'import pymeshlab'` \
finds (or --python PATH); loaded by every MeshSet without load_plugin\n  \
--prefix DIR     DIR/lib/meshlab/plugins/ (--variant gui: MeshLab 2025.07's layout) or \
DIR/lib/<multiarch>/meshlab/plugins/ (--variant meshlab2020: Debian's layout)\n\n\
The plugin is taken from --plugin, else target/meshlab/<variant>/ under the current folder, \
else beside the target folder of this plantscan binary. A file at the destination that is not \
a plantscan plugin is never replaced.\n\nExamples:\n  \
meshlab-plugin/build.sh pymeshlab && plantscan meshlab install --pymeshlab\n  \
plantscan meshlab install --pymeshlab --python ~/venv/bin/python\n  \
meshlab-plugin/build.sh gui && plantscan meshlab install --prefix ~/MeshLab/usr --variant gui"
)]
pub struct InstallArgs {
    /// Install into the plugins folder of the Python pymeshlab package.
    #[arg(long)]
    pub pymeshlab: bool,
    /// Install under this MeshLab prefix (needs --variant gui or meshlab2020).
    #[arg(long, value_name = "DIR")]
    pub prefix: Option<PathBuf>,
    /// Which build to install (default: pymeshlab with --pymeshlab).
    #[arg(long, value_enum)]
    pub variant: Option<Variant>,
    /// Python interpreter whose pymeshlab to install into (default: python3).
    #[arg(long, value_name = "PATH", requires = "pymeshlab")]
    pub python: Option<PathBuf>,
    /// The plugin file to install (default: found as described below).
    #[arg(long, value_name = "FILE")]
    pub plugin: Option<PathBuf>,
}

/// Runs the command.
pub fn run(a: Args, g: Global) -> Result<()> {
    match a.command {
        Sub::Install(i) => install(&i, g),
    }
}

fn variant_of(a: &InstallArgs) -> Result<Variant> {
    match (a.pymeshlab, a.variant) {
        (true, None | Some(Variant::Pymeshlab)) => Ok(Variant::Pymeshlab),
        (true, Some(v)) => Err(Error::option(
            "variant",
            format!(
                "--pymeshlab takes the pymeshlab build, not {} (use --prefix for it)",
                v.name()
            ),
        )
        .into()),
        (false, Some(Variant::Pymeshlab)) => Err(Error::option(
            "variant",
            "the pymeshlab build installs with --pymeshlab, not into a prefix",
        )
        .into()),
        (false, Some(v)) => Ok(v),
        (false, None) => Err(Error::option(
            "variant",
            "--prefix needs --variant gui (MeshLab 2025.07 desktop) or --variant meshlab2020 \
             (Debian 12 meshlab)",
        )
        .into()),
    }
}

/// Whether `bytes` look like a plantscan plugin: an ELF file with the
/// plugin's class name in it.
pub fn is_plantscan_plugin(bytes: &[u8]) -> bool {
    bytes.starts_with(b"\x7fELF")
        && bytes
            .windows(PLUGIN_MARKER.len())
            .any(|w| w == PLUGIN_MARKER)
}

/// Where the built plugin of `v` is looked for, in order.
fn candidates(v: Variant) -> Vec<PathBuf> {
    let rel = Path::new("meshlab").join(v.name()).join(PLUGIN_FILE);
    let mut c = Vec::new();
    if let Ok(cwd) = std::env::current_dir() {
        c.push(cwd.join("target").join(&rel));
    }
    // target/<profile>/plantscan -> target/meshlab/<variant>/
    if let Some(target) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().and_then(Path::parent).map(Path::to_path_buf))
    {
        let p = target.join(&rel);
        if !c.contains(&p) {
            c.push(p);
        }
    }
    c
}

fn find_plugin(a: &InstallArgs, v: Variant) -> Result<PathBuf> {
    if let Some(p) = &a.plugin {
        if !p.is_file() {
            return Err(CliError::Input(format!("--plugin {}: no such file", p.display())).into());
        }
        return Ok(p.clone());
    }
    let c = candidates(v);
    if let Some(p) = c.iter().find(|p| p.is_file()) {
        return Ok(p.clone());
    }
    let tried: Vec<String> = c.iter().map(|p| p.display().to_string()).collect();
    Err(CliError::Input(format!(
        "the {} plugin is not built (looked for {}); build it with `meshlab-plugin/build.sh {}` \
         in the plantscan source tree, or give --plugin FILE",
        v.name(),
        tried.join(", "),
        v.name()
    ))
    .into())
}

/// The multiarch triplet Debian's meshlab uses (`x86_64-linux-gnu`, ...).
fn multiarch() -> String {
    let arch = match std::env::consts::ARCH {
        "x86" => "i386",
        a => a,
    };
    let abi = if arch == "arm" { "gnueabihf" } else { "gnu" };
    format!("{arch}-linux-{abi}")
}

fn pymeshlab_dir(python: &Path) -> Result<PathBuf> {
    let out = Command::new(python)
        .args([
            "-c",
            "import os, pymeshlab; print(os.path.dirname(os.path.abspath(pymeshlab.__file__)))",
        ])
        .output()
        .map_err(|e| CliError::Input(format!("cannot run {}: {e}", python.display())))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        return Err(CliError::Input(format!(
            "{} cannot import pymeshlab ({}); install it (`pip install pymeshlab==2025.7.post1`) \
             or give --python PATH of an interpreter that has it",
            python.display(),
            err.trim().lines().last().unwrap_or("no message")
        ))
        .into());
    }
    let dir = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
    if !dir.is_dir() {
        bail!(
            "{} reported pymeshlab at {}, which is not a folder",
            python.display(),
            dir.display()
        );
    }
    Ok(dir)
}

/// The folder the plugin goes into.
fn destination_dir(a: &InstallArgs, v: Variant) -> Result<PathBuf> {
    if a.pymeshlab {
        let python = a.python.clone().unwrap_or_else(|| PathBuf::from("python3"));
        return Ok(pymeshlab_dir(&python)?.join("lib").join("plugins"));
    }
    let prefix = a.prefix.as_ref().expect("clap: --pymeshlab or --prefix");
    Ok(match v {
        Variant::Meshlab2020 => prefix.join("lib").join(multiarch()).join("meshlab"),
        _ => prefix.join("lib").join("meshlab"),
    }
    .join("plugins"))
}

fn install(a: &InstallArgs, g: Global) -> Result<()> {
    let v = variant_of(a)?;
    let src = find_plugin(a, v)?;
    let bytes = std::fs::read(&src)
        .map_err(|e| CliError::Input(format!("cannot read {}: {e}", src.display())))?;
    if !is_plantscan_plugin(&bytes) {
        return Err(CliError::Input(format!(
            "{} is not a plantscan MeshLab plugin (an ELF library holding {})",
            src.display(),
            String::from_utf8_lossy(PLUGIN_MARKER)
        ))
        .into());
    }
    let dir = destination_dir(a, v)?;
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let dest = dir.join(PLUGIN_FILE);
    let replaced =
        match std::fs::read(&dest) {
            Ok(old) if !is_plantscan_plugin(&old) => return Err(Error::io(
                &dest,
                std::io::Error::new(
                    std::io::ErrorKind::AlreadyExists,
                    "exists and is not a plantscan plugin; not replaced (remove it yourself if \
                     it should go)",
                ),
            )
            .into()),
            Ok(old) => Some(old == bytes),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => return Err(Error::io(&dest, e).into()),
        };
    io::write_atomic(&dest, std::slice::from_ref(&src), |w| w.write_all(&bytes))
        .with_context(|| format!("installing {}", src.display()))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&dest, std::fs::Permissions::from_mode(0o755))
            .map_err(|e| Error::io(&dest, e))?;
    }
    if g.json {
        return super::print_json(&serde_json::json!({
            "variant": v.name(),
            "plugin": src,
            "installed": dest,
            "replaced": replaced.is_some(),
            "unchanged": replaced == Some(true),
        }));
    }
    if !g.quiet {
        let what = match replaced {
            None => "installed",
            Some(true) => "reinstalled (unchanged)",
            Some(false) => "updated",
        };
        println!("{what} {} plugin: {}", v.name(), dest.display());
        println!("  from {}", src.display());
    }
    Ok(())
}
