//! Dependencies point one way (ARCHITECTURE.md): shared-types depends on nothing in the
//! workspace, the IPC layer only on shared-types, services never on each other, and nothing
//! on the CLI. Checked over `cargo metadata` so a new edge fails the build's tests.

use std::collections::{BTreeMap, BTreeSet};

#[test]
fn workspace_dependencies_point_one_way() {
    let out = std::process::Command::new(env!("CARGO"))
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo metadata");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let packages = meta["packages"].as_array().unwrap();
    let members: BTreeSet<&str> = packages
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    let mut deps: BTreeMap<&str, BTreeSet<&str>> = BTreeMap::new();
    for p in packages {
        let name = p["name"].as_str().unwrap();
        let entry = deps.entry(name).or_default();
        for d in p["dependencies"].as_array().unwrap() {
            let dep = d["name"].as_str().unwrap();
            if members.contains(dep) && d["kind"].is_null() {
                entry.insert(dep);
            }
        }
    }
    let allowed: BTreeMap<&str, &[&str]> = BTreeMap::from([
        ("balance-types", &[][..]),
        ("balance-ipc", &["balance-types"][..]),
        ("balance-plant", &["balance-types", "balance-ipc"][..]),
        (
            "balance-sensor-noise",
            &["balance-types", "balance-ipc"][..],
        ),
        ("balance-controller", &["balance-types", "balance-ipc"][..]),
        ("balance-dashboards", &["balance-types"][..]),
        (
            "balance-logger",
            &["balance-types", "balance-ipc", "balance-dashboards"][..],
        ),
    ]);
    for (package, its_deps) in &deps {
        if let Some(ok) = allowed.get(package) {
            for d in its_deps {
                assert!(ok.contains(d), "{package} must not depend on {d}");
            }
        } else {
            assert_eq!(
                *package, "balance-cli",
                "new workspace member {package}: add it to this test and ARCHITECTURE.md"
            );
        }
    }
    for (package, its_deps) in &deps {
        assert!(
            !its_deps.contains("balance-cli"),
            "{package} depends on the CLI, which is a leaf"
        );
    }
}
