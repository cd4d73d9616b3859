//! Files written whole or not at all: a temporary file beside the target, synced, renamed over
//! it, and the rename synced, so a reader (or a run killed mid-write) sees either the old file
//! or the new one. Checkpoints, priors and run summaries are written this way.

use std::io::Write;
use std::path::Path;

/// Writes `bytes` to `path` atomically (creating its directory).
pub fn write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_with(path, |w| w.write_all(bytes))
}

/// Writes what `fill` writes to `path` atomically (creating its directory), through a buffer:
/// a large file is streamed to disk, never held whole in memory. An error from `fill` leaves
/// the old file as it was.
pub fn write_with(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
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
        let mut f = std::io::BufWriter::with_capacity(1 << 16, std::fs::File::create(&tmp)?);
        fill(&mut f)?;
        let f = f.into_inner().map_err(|e| e.into_error())?;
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

    #[test]
    fn a_streamed_file_that_fails_midway_leaves_the_old_one_and_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("x.bin");
        super::write(&f, b"old").unwrap();
        // more than the buffer holds, so part of it reaches the temporary file before the error
        let err = super::write_with(&f, |w| {
            w.write_all(&vec![7u8; 1 << 18])?;
            Err(std::io::Error::other("encoding failed"))
        })
        .unwrap_err();
        assert_eq!(err.to_string(), "encoding failed");
        assert_eq!(std::fs::read(&f).unwrap(), b"old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        super::write_with(&f, |w| w.write_all(&[1u8; 100_000])).unwrap();
        assert_eq!(std::fs::read(&f).unwrap(), vec![1u8; 100_000]);
    }
}
