//! `plantscan meshlab install` with a fake plugin file (no MeshLab needed):
//! where it goes, what it refuses, which exit codes.

use std::path::Path;
use std::process::Command;

mod common;
use common::*;

/// An ELF-looking file holding the plugin's class name, made unique by `tag`.
fn fake_plugin(path: &Path, tag: &str) -> Vec<u8> {
    let mut b = b"\x7fELF\x02\x01\x01\0fake plugin ".to_vec();
    b.extend_from_slice(b"FilterPlantscanPlugin ");
    b.extend_from_slice(tag.as_bytes());
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, &b).unwrap();
    b
}

#[test]
fn install_into_a_prefix_finds_the_build_and_replaces_only_plantscan_plugins() {
    let dir = tempfile::tempdir().unwrap();
    let work = dir.path();
    let built = fake_plugin(
        &work.join("target/meshlab/gui/libfilter_plantscan.so"),
        "build 1",
    );
    let prefix = work.join("prefix");
    let dest = prefix.join("lib/meshlab/plugins/libfilter_plantscan.so");

    // found under ./target/meshlab/gui, installed, the path reported
    let o = plantscan_in(
        Some(work),
        &[
            "--json",
            "meshlab",
            "install",
            "--prefix",
            p(&prefix),
            "--variant",
            "gui",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["installed"].as_str().unwrap(), p(&dest));
    assert_eq!(j["replaced"], false);
    assert_eq!(std::fs::read(&dest).unwrap(), built);

    // a new build replaces the installed plantscan plugin
    let newer = fake_plugin(
        &work.join("target/meshlab/gui/libfilter_plantscan.so"),
        "build 2",
    );
    let o = plantscan_in(
        Some(work),
        &[
            "meshlab",
            "install",
            "--prefix",
            p(&prefix),
            "--variant",
            "gui",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains(p(&dest)),
        "{}",
        text(&o)
    );
    assert_eq!(std::fs::read(&dest).unwrap(), newer);

    // a foreign file of the same name is never replaced (exit 4)
    std::fs::write(&dest, b"\x7fELF somebody else's plugin").unwrap();
    let o = plantscan_in(
        Some(work),
        &[
            "meshlab",
            "install",
            "--prefix",
            p(&prefix),
            "--variant",
            "gui",
        ],
    );
    assert_eq!(o.status.code(), Some(4), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("not a plantscan plugin"),
        "{}",
        text(&o)
    );
    assert_eq!(
        std::fs::read(&dest).unwrap(),
        b"\x7fELF somebody else's plugin"
    );
}

#[test]
fn install_meshlab2020_uses_debians_multiarch_layout_and_an_explicit_plugin() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("elsewhere/libfilter_plantscan.so");
    let built = fake_plugin(&src, "2020");
    let prefix = dir.path().join("p");
    let o = plantscan_in(
        Some(dir.path()),
        &[
            "--json",
            "meshlab",
            "install",
            "--prefix",
            p(&prefix),
            "--variant",
            "meshlab2020",
            "--plugin",
            p(&src),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let dest = Path::new(j["installed"].as_str().unwrap()).to_path_buf();
    assert!(dest.starts_with(prefix.join("lib")), "{}", dest.display());
    assert!(
        dest.ends_with("meshlab/plugins/libfilter_plantscan.so"),
        "{}",
        dest.display()
    );
    let triplet = dest.parent().unwrap().parent().unwrap().parent().unwrap();
    assert!(
        triplet
            .file_name()
            .unwrap()
            .to_str()
            .unwrap()
            .contains("-linux-"),
        "{}",
        dest.display()
    );
    assert_eq!(std::fs::read(&dest).unwrap(), built);
}

#[test]
fn missing_or_wrong_plugins_and_options_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = dir.path().join("prefix");
    // nothing built: exit 3 naming the build command. A link to the binary
    // outside this build's target dir, so a plugin built there is not found.
    let exe = dir.path().join("bin/profile/plantscan");
    std::fs::create_dir_all(exe.parent().unwrap()).unwrap();
    if std::fs::hard_link(env!("CARGO_BIN_EXE_plantscan"), &exe).is_err() {
        std::fs::copy(env!("CARGO_BIN_EXE_plantscan"), &exe).unwrap();
    }
    let o = Command::new(&exe)
        .args([
            "meshlab",
            "install",
            "--prefix",
            p(&prefix),
            "--variant",
            "gui",
        ])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("meshlab-plugin/build.sh gui"),
        "{}",
        text(&o)
    );
    assert!(!prefix.exists());
    // a file that is not a plantscan plugin is not installed
    let junk = dir.path().join("junk.so");
    std::fs::write(&junk, b"\x7fELF not ours").unwrap();
    let o = plantscan_in(
        Some(dir.path()),
        &[
            "meshlab",
            "install",
            "--prefix",
            p(&prefix),
            "--variant",
            "gui",
            "--plugin",
            p(&junk),
        ],
    );
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    assert!(!prefix.exists());
    // --prefix without a variant, pymeshlab build into a prefix: usage errors
    for args in [
        vec!["meshlab", "install", "--prefix", p(&prefix)],
        vec![
            "meshlab",
            "install",
            "--prefix",
            p(&prefix),
            "--variant",
            "pymeshlab",
        ],
        vec!["meshlab", "install", "--pymeshlab", "--variant", "gui"],
        vec!["meshlab", "install"],
    ] {
        let o = plantscan_in(Some(dir.path()), &args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
    }
    // --pymeshlab with an interpreter that has no pymeshlab: exit 3
    fake_plugin(
        &dir.path()
            .join("target/meshlab/pymeshlab/libfilter_plantscan.so"),
        "py",
    );
    let o = plantscan_in(
        Some(dir.path()),
        &[
            "meshlab",
            "install",
            "--pymeshlab",
            "--python",
            p(&dir.path().join("no-such-python")),
        ],
    );
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("no-such-python"),
        "{}",
        text(&o)
    );
}
