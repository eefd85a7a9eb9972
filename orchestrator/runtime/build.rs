//! Build facts for `swarm --version` and `summary.json`: the git commit the binary was built
//! from (with `-dirty` when the work tree had changes), the build profile, and the versions of
//! the main dependencies as Cargo.lock resolved them.

use std::path::Path;
use std::process::Command;

fn git(args: &[&str], dir: &Path) -> Option<String> {
    let out = Command::new("git")
        .args(args)
        .current_dir(dir)
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_owned())
}

fn main() {
    let manifest = std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| ".".into());
    let root = Path::new(&manifest).join("../..");
    let commit = match git(&["rev-parse", "--short=12", "HEAD"], &root) {
        Some(c) if !c.is_empty() => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"], &root)
                .is_some_and(|s| !s.is_empty());
            if dirty { format!("{c}-dirty") } else { c }
        }
        _ => "unknown".to_owned(),
    };
    println!("cargo:rustc-env=SWARM_GIT_COMMIT={commit}");
    let profile = std::env::var("PROFILE").unwrap_or_else(|_| "unknown".into());
    println!("cargo:rustc-env=SWARM_BUILD_PROFILE={profile}");
    let lock = std::fs::read_to_string(root.join("Cargo.lock")).unwrap_or_default();
    let version = |name: &str| {
        let key = format!("name = \"{name}\"\nversion = \"");
        lock.find(&key)
            .and_then(|i| lock[i + key.len()..].split('"').next())
            .unwrap_or("unknown")
            .to_owned()
    };
    let deps: Vec<String> = ["iceoryx2", "zenoh", "opencv", "rerun"]
        .iter()
        .map(|n| format!("{n}={}", version(n)))
        .collect();
    println!("cargo:rustc-env=SWARM_DEP_VERSIONS={}", deps.join(","));
    for p in [".git/HEAD", ".git/index", "Cargo.lock"] {
        println!("cargo:rerun-if-changed={}", root.join(p).display());
    }
    if let Some(head) = std::fs::read_to_string(root.join(".git/HEAD")).ok()
        && let Some(r) = head.strip_prefix("ref: ")
    {
        println!(
            "cargo:rerun-if-changed={}",
            root.join(".git").join(r.trim()).display()
        );
    }
}
