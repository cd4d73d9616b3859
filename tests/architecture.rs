//! The dependency rule: the learning core (the crate apc_core) has no ROS, DDS, bags or CLI in
//! its dependency tree, read from cargo's own resolution; and no cycle among either crate's
//! top-level modules, read from the sources.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// `module -> modules it names as crate::X` in the crate whose sources are in `src` (relative to
/// the repository), test code and comments left out.
fn graph(src: &str) -> BTreeMap<String, BTreeSet<String>> {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join(src);
    let mut stack = vec![src.clone()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let rel = path
                .strip_prefix(&src)
                .unwrap()
                .to_string_lossy()
                .to_string();
            if path.is_dir() {
                if rel != "bin" && !rel.ends_with("/tests") && rel != "tests" {
                    stack.push(path);
                }
                continue;
            }
            if !rel.ends_with(".rs") || rel == "lib.rs" || rel.ends_with("tests.rs") {
                continue;
            }
            let top = rel
                .split('/')
                .next()
                .unwrap()
                .trim_end_matches(".rs")
                .to_string();
            let text = std::fs::read_to_string(&path).unwrap();
            let code = text.split("#[cfg(test)]").next().unwrap();
            let deps = g.entry(top.clone()).or_default();
            for line in code.lines().filter(|l| !l.trim_start().starts_with("//")) {
                for part in line.split("crate::").skip(1) {
                    let name: String = part
                        .chars()
                        .take_while(|c| c.is_alphanumeric() || *c == '_')
                        .collect();
                    if !name.is_empty() && name != top {
                        deps.insert(name);
                    }
                }
            }
        }
    }
    g
}

#[test]
fn the_top_level_modules_import_each_other_without_a_cycle() {
    for (src, least) in [("src", 8), ("core/src", 10)] {
        no_cycle(&graph(src), src, least);
    }
}

fn no_cycle(g: &BTreeMap<String, BTreeSet<String>>, src: &str, least: usize) {
    assert!(g.len() >= least, "read {} modules in {src}", g.len());
    // Depth-first search for a back edge.
    fn visit(
        u: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        path: &mut Vec<String>,
    ) {
        state.insert(u.to_string(), 1);
        path.push(u.to_string());
        for v in g.get(u).into_iter().flatten() {
            match state.get(v.as_str()) {
                Some(1) => panic!("import cycle: {} -> {v}", path.join(" -> ")),
                Some(_) => {}
                None => visit(v, g, state, path),
            }
        }
        path.pop();
        state.insert(u.to_string(), 2);
    }
    let mut state = BTreeMap::new();
    for u in g.keys() {
        if !state.contains_key(u.as_str()) {
            visit(u, g, &mut state, &mut Vec::new());
        }
    }
}

/// Every package in apc_core's dependency tree (normal and build dependencies) with its
/// default features, as cargo resolves it.
fn core_tree() -> Vec<String> {
    let out = std::process::Command::new(env!("CARGO"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["tree", "--offline", "-p", "apc_core", "-e", "normal,build"])
        .args(["--prefix", "none", "--format", "{p}"])
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect()
}

#[test]
fn the_learning_core_builds_without_ros_dds_bags_or_the_cli() {
    let adapters = [
        "ros2-client",
        "rustdds",
        "tokio",
        "mio",
        "openssl",
        "openssl-sys",
        "clap",
        "mcap",
        "rusqlite",
        "cdr-encoding",
        "urdf-rs",
        "indicatif",
        "apc_rl",
    ];
    let tree = core_tree();
    assert!(tree.iter().any(|p| p == "burn"), "{tree:?}");
    for a in adapters {
        assert!(!tree.iter().any(|p| p == a), "apc_core depends on {a}");
    }
}

/// Every text file of the repository, outside build output, runs and virtual environments.
fn text_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.')
            || ["target", "runs", "keystore", "build", "install", "vendor"].contains(&name.as_str())
        {
            continue;
        }
        if path.is_dir() {
            text_files(&path, out);
        } else if ["md", "rs", "py", "sh", "yaml", "toml", "msg", "txt", "xml"]
            .iter()
            .any(|ext| path.extension().is_some_and(|e| e == *ext))
        {
            out.push(path);
        }
    }
}

/// Where `text` narrates the periods the work was done in or names a tracker's entry by number
/// (the repository speaks of the project; how the work was done is git's history and
/// CHANGELOG.md).
fn narration(text: &str) -> Option<String> {
    let lower = text.to_lowercase();
    let word = ["ses", "sion"].concat();
    let issue = ["iss", "ue"].concat();
    let alnum = |c: Option<char>| c.is_some_and(char::is_alphanumeric);
    for (i, _) in lower.match_indices(&word) {
        let before = lower[..i].chars().next_back();
        let after = lower[i + word.len()..]
            .trim_start_matches('s')
            .chars()
            .next();
        if !alnum(before) && !alnum(after) {
            return Some(lower[i..].chars().take(40).collect());
        }
    }
    for (i, _) in lower.match_indices(&issue) {
        let rest = lower[i + issue.len()..].trim_start_matches([' ', '#', '_', '-']);
        if rest.chars().next().is_some_and(|c| c.is_ascii_digit()) {
            return Some(lower[i..].chars().take(40).collect());
        }
    }
    None
}

#[test]
fn no_file_narrates_how_the_work_was_done() {
    assert!(narration("the twelfth sessio\u{6e} measured").is_some());
    assert!(narration(&format!("see {}17", ["iss", "ue"].concat())).is_some());
    assert!(narration("an issue with the issuer; possession").is_none());
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    text_files(root, &mut files);
    assert!(files.len() > 100, "found only {} files", files.len());
    let offenders: Vec<String> = files
        .iter()
        .filter_map(|f| {
            let text = std::fs::read_to_string(f).ok()?;
            narration(&text).map(|hit| format!("{}: {hit:?}", f.display()))
        })
        .collect();
    assert!(offenders.is_empty(), "{offenders:#?}");
}
