//! The run folder's logs when a run resumes from a checkpoint: rows written after the
//! checkpoint's step describe steps the resumed agent never saw (it continues from the
//! checkpoint), so they are cut before the resumed run appends its own, and the logs then
//! read as one run.

use std::io::Write;
use std::path::Path;

/// Keeps the header and the rows of `episodes.csv` whose `end_step` (third column) is at most
/// `steps`, and the header and first `steps` rows (decisions) of `selection.csv`, in `dir`.
/// Each file is rewritten atomically (a temporary file renamed over it); a missing file is
/// left missing. Returns the number of rows removed from each.
pub fn trim_to_step(dir: &Path, steps: u64) -> std::io::Result<(usize, usize)> {
    let episodes = trim(&dir.join("episodes.csv"), |_, row| {
        row.split(',')
            .nth(2)
            .and_then(|s| s.parse::<u64>().ok())
            .is_some_and(|end| end <= steps)
    })?;
    let selection = trim(&dir.join("selection.csv"), |i, _| (i as u64) < steps)?;
    Ok((episodes, selection))
}

fn trim(path: &Path, keep: impl Fn(usize, &str) -> bool) -> std::io::Result<usize> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(0);
    };
    let mut lines = text.lines();
    let Some(header) = lines.next() else {
        return Ok(0);
    };
    let rows: Vec<&str> = lines.collect();
    let kept: Vec<&str> = rows
        .iter()
        .enumerate()
        .filter(|(i, r)| keep(*i, r))
        .map(|(_, r)| *r)
        .collect();
    let removed = rows.len() - kept.len();
    if removed == 0 {
        return Ok(0);
    }
    let tmp = path.with_extension("csv.trim");
    {
        let mut f = std::io::BufWriter::new(std::fs::File::create(&tmp)?);
        writeln!(f, "{header}")?;
        for r in kept {
            writeln!(f, "{r}")?;
        }
        f.into_inner().map_err(|e| e.into_error())?.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_after_the_checkpoint_step_are_cut_and_the_rest_kept_in_order() -> std::io::Result<()> {
        let dir = tempfile::tempdir()?;
        std::fs::write(
            dir.path().join("episodes.csv"),
            "env,episode,end_step,length\n/env0,0,400,400\n/env1,0,405,400\n/env0,1,800,400\n",
        )?;
        let sel: String = (0..10)
            .map(|i| format!("/env0,0,{i},0,1,0.5;0.5\n"))
            .collect();
        std::fs::write(
            dir.path().join("selection.csv"),
            format!("env,episode,step,chosen,warmup,probabilities\n{sel}"),
        )?;
        assert_eq!(trim_to_step(dir.path(), 405)?, (1, 0));
        assert_eq!(trim_to_step(dir.path(), 6)?, (2, 4));
        let episodes = std::fs::read_to_string(dir.path().join("episodes.csv"))?;
        assert_eq!(episodes, "env,episode,end_step,length\n");
        let selection = std::fs::read_to_string(dir.path().join("selection.csv"))?;
        assert_eq!(selection.lines().count(), 7);
        assert!(
            selection
                .lines()
                .last()
                .is_some_and(|l| l.starts_with("/env0,0,5,"))
        );
        // Nothing to cut, or no logs at all: nothing changes.
        assert_eq!(trim_to_step(dir.path(), 6)?, (0, 0));
        let empty = tempfile::tempdir()?;
        assert_eq!(trim_to_step(empty.path(), 0)?, (0, 0));
        Ok(())
    }
}
