//! Files written whole or not at all: a temporary file beside the target, synced, renamed over
//! it, and the rename synced, so a reader (or a run killed mid-write) sees either the old file
//! or the new one. Checkpoints, priors and run summaries are written this way.

use std::io::Write;
use std::path::Path;

/// Writes `bytes` to `path` atomically (creating its directory).
pub fn write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        // Make the rename itself durable.
        std::fs::File::open(dir)?.sync_all()
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_file_is_replaced_whole_and_a_failed_write_leaves_the_old_one() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("sub/x.bin");
        super::write(&f, b"first").unwrap();
        super::write(&f, b"second").unwrap();
        assert_eq!(std::fs::read(&f).unwrap(), b"second");
        // A target that is a directory cannot be replaced: an error, the directory intact.
        let d = dir.path().join("d");
        std::fs::create_dir_all(d.join("inner")).unwrap();
        assert!(super::write(&d, b"x").is_err());
        assert!(d.join("inner").is_dir());
        // No temporary file is left behind.
        let left: Vec<_> = std::fs::read_dir(dir.path().join("sub")).unwrap().collect();
        assert_eq!(left.len(), 1);
    }
}
