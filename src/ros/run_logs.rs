//! The run folder's logs: the row types of `episodes.csv` ([`EpisodeRow`], one format for
//! `apc run` and `apc sim`) and `selection.csv` ([`SelectionRow`]), written and read by their
//! header names with the csv crate; the append-only [`CsvLog`] the node writes them with; and
//! cutting the logs when a run resumes from a checkpoint: rows written after the checkpoint's step describe
//! steps the resumed agent never saw (it continues from the checkpoint), so they are cut before
//! the resumed run appends its own, and the logs then read as one run.

use anyhow::{Context as _, Result};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// One finished episode: a row of `episodes.csv`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    /// The environment's namespace (`/` for the root); `sim` for `apc sim`.
    pub env: String,
    /// The episode's number in its environment.
    pub episode: u64,
    /// Environment steps of the run (all environments together) when it ended.
    pub end_step: u64,
    /// Its steps.
    pub length: u64,
    /// Its return.
    #[serde(rename = "return")]
    pub episode_return: f64,
    /// 1 when it succeeded, else 0.
    pub success: u8,
    /// Steps each actor acted, `;`-separated in actor order.
    pub chosen_per_actor: String,
    /// Each actor's latest mean `min(Q1, Q2)`, `;`-separated (NaN before its first update;
    /// empty where not measured).
    pub mean_q: String,
    /// Each actor's latest mean `log pi`, likewise.
    pub mean_log_pi: String,
    /// Each actor's share of reward-shared latents outside its bound, likewise.
    pub latents_out_of_bound: String,
}

/// One decision of the selector: a row of `selection.csv`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SelectionRow {
    /// The environment's namespace.
    pub env: String,
    /// The episode's number in its environment.
    pub episode: u64,
    /// The step within the episode.
    pub step: u64,
    /// The acting actor's index.
    pub chosen: u32,
    /// 1 during the warm-up, else 0.
    pub warmup: u8,
    /// Each actor's selection probability, `;`-separated in actor order.
    pub probabilities: String,
    /// Each actor's `min(Q1, Q2)` of its own latent, likewise.
    pub q_values: String,
}

/// One window of decisions ([`crate::apc::windows::Window`]): a row of `windows.csv`. Per-actor
/// fields are `;`-separated in actor order, NaN where the window had nothing to average.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WindowRow {
    /// Steps stored at the window's last decision.
    pub end_step: u64,
    /// Decisions in the window.
    pub decisions: u64,
    /// Share of warm-up decisions.
    pub warmup_share: f64,
    /// Share of the decisions that chose each actor.
    pub chosen_share: String,
    /// Each actor's mean `min(Q1, Q2)` at the decisions (after the warm-up).
    pub mean_q: String,
    /// Mean of the best actor's Q minus the second best's at each decision.
    pub q_gap: f64,
    /// Each actor's share of reward-shared latents outside the latent bound.
    pub shared_out_of_bound: String,
    /// Each actor's mean |z| of reward-shared latents.
    pub shared_abs_z: String,
    /// Each actor's share of chosen actions clamped to the action bounds.
    pub clamped_share: String,
    /// Each actor's mean `log pi` over the window's update rounds.
    pub mean_log_pi: String,
}

impl From<&crate::apc::windows::Window> for WindowRow {
    fn from(w: &crate::apc::windows::Window) -> Self {
        Self {
            end_step: w.end_step,
            decisions: w.decisions,
            warmup_share: w.warmup_share,
            chosen_share: joined(&w.chosen_share, 4),
            mean_q: joined(&w.mean_q, 3),
            q_gap: w.q_gap,
            shared_out_of_bound: joined(&w.shared_out_of_bound, 4),
            shared_abs_z: joined(&w.shared_abs_z, 4),
            clamped_share: joined(&w.clamped_share, 4),
            mean_log_pi: joined(&w.mean_log_pi, 4),
        }
    }
}

impl WindowRow {
    /// The row as one CSV line with its newline.
    pub fn to_line(&self) -> String {
        line(self)
    }
}

/// `windows.csv`'s header line (without the newline).
pub const WINDOWS_HEADER: &str = "end_step,decisions,warmup_share,chosen_share,mean_q,q_gap,shared_out_of_bound,shared_abs_z,clamped_share,mean_log_pi";

/// Every row of a `windows.csv`, read by its header.
pub fn read_windows(path: &Path) -> Result<Vec<WindowRow>, String> {
    read(path)
}

/// `selection.csv`'s header line (without the newline).
pub const SELECTION_HEADER: &str = "env,episode,step,chosen,warmup,probabilities,q_values";

/// Every row of a `selection.csv`, read by its header; a bad row is an error naming the file.
pub fn read_selection(path: &Path) -> Result<Vec<SelectionRow>, String> {
    read(path)
}

/// `episodes.csv`'s header line (without the newline).
pub const EPISODES_HEADER: &str = "env,episode,end_step,length,return,success,chosen_per_actor,mean_q,mean_log_pi,latents_out_of_bound";

/// `row` as one CSV line with its newline (one write: a process killed mid-row leaves no torn
/// line).
fn line<T: Serialize>(row: &T) -> String {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    // A struct of plain fields always serializes.
    let _ = w.serialize(row);
    String::from_utf8(w.into_inner().unwrap_or_default()).unwrap_or_default()
}

fn read<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Vec<T>, String> {
    let mut r = csv::Reader::from_path(path).map_err(|e| format!("{}: {e}", path.display()))?;
    r.deserialize()
        .map(|row| row.map_err(|e| format!("{}: {e}", path.display())))
        .collect()
}

impl EpisodeRow {
    /// The row as one CSV line with its newline.
    pub fn to_line(&self) -> String {
        line(self)
    }
}

impl SelectionRow {
    /// The row as one CSV line with its newline.
    pub fn to_line(&self) -> String {
        line(self)
    }
}

/// Every row of an `episodes.csv`, read by its header; a bad row is an error naming the file
/// and the line.
pub fn read_episodes(path: &Path) -> Result<Vec<EpisodeRow>, String> {
    read(path)
}

/// Keeps the header and the rows of `episodes.csv` and `windows.csv` whose `end_step` is at
/// most `steps`, and the header and first `steps` rows (decisions) of `selection.csv`, in `dir`.
/// Each file is rewritten atomically (a temporary file renamed over it); a missing file is
/// left missing. Returns the number of rows removed from each.
pub fn trim_to_step(dir: &Path, steps: u64) -> std::io::Result<(usize, usize)> {
    // `end_step` found by its header name (the fields before it hold no commas).
    let episodes = trim_by_end_step(&dir.join("episodes.csv"), steps)?;
    trim_by_end_step(&dir.join("windows.csv"), steps)?;
    let selection = trim(&dir.join("selection.csv"), |i, _| (i as u64) < steps)?;
    Ok((episodes, selection))
}

/// Keeps the rows of `path` whose `end_step` is at most `steps`.
fn trim_by_end_step(path: &Path, steps: u64) -> std::io::Result<usize> {
    // `end_step` found by its header name (the fields before it hold no commas).
    let column = std::fs::read_to_string(path)
        .ok()
        .and_then(|t| t.lines().next()?.split(',').position(|h| h == "end_step"));
    trim(path, |_, row| {
        column
            .and_then(|c| row.split(',').nth(c))
            .and_then(|s| s.parse::<u64>().ok())
            .is_some_and(|end| end <= steps)
    })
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

/// An append-only CSV log (`episodes.csv`, `selection.csv`): one whole row per write.
pub struct CsvLog {
    file: std::fs::File,
    path: PathBuf,
}

impl CsvLog {
    /// Opens `path` for appending, writing `header` first when it is new or empty.
    pub fn open(path: &std::path::Path, header: &str) -> Result<Self> {
        if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        let new = !path.exists() || std::fs::metadata(path)?.len() == 0;
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        if new {
            writeln!(file, "{header}")?;
        }
        Ok(Self {
            file,
            path: path.to_path_buf(),
        })
    }

    /// Appends one whole row (one write: a process killed mid-row leaves no torn line); a
    /// failure (a full disk) is returned as a message naming the file, for a rate-limited
    /// warning: the robot's control does not stop for a log.
    pub fn append(&mut self, row: &str) -> Result<(), String> {
        self.file
            .write_all(row.as_bytes())
            .map_err(|e| format!("cannot write {}: {e}", self.path.display()))
    }
}

/// `xs` as one CSV field: `;`-separated, `digits` decimals.
pub fn joined(xs: &[f64], digits: usize) -> String {
    let v: Vec<String> = xs.iter().map(|x| format!("{x:.digits$}")).collect();
    v.join(";")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_episode_row_is_written_and_read_back_by_its_header() {
        let row = EpisodeRow {
            env: "/env0".into(),
            episode: 3,
            end_step: 1200,
            length: 400,
            episode_return: -12.5,
            success: 1,
            chosen_per_actor: "300;100".into(),
            mean_q: "1.250;-0.500".into(),
            mean_log_pi: "NaN;0.1000".into(),
            latents_out_of_bound: "0.0000;0.0100".into(),
        };
        let line = row.to_line();
        assert!(
            line.ends_with('\n') && line.lines().count() == 1,
            "{line:?}"
        );
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episodes.csv");
        std::fs::write(&path, format!("{EPISODES_HEADER}\n{line}{line}")).unwrap();
        assert_eq!(read_episodes(&path).unwrap(), vec![row.clone(), row]);
        // The header is the row type's field names, in order.
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(read_episodes(&path).unwrap()[0].clone())
            .unwrap();
        let written = String::from_utf8(w.into_inner().unwrap()).unwrap();
        assert_eq!(written.lines().next(), Some(EPISODES_HEADER));
        let sel = SelectionRow {
            env: "/".into(),
            episode: 0,
            step: 7,
            chosen: 1,
            warmup: 0,
            probabilities: "0.2500;0.7500".into(),
            q_values: "-1.000;0.099".into(),
        };
        let sel_path = dir.path().join("selection.csv");
        std::fs::write(&sel_path, format!("{SELECTION_HEADER}\n{}", sel.to_line())).unwrap();
        assert_eq!(read_selection(&sel_path).unwrap(), vec![sel]);
        // A damaged row is an error naming the file.
        std::fs::write(&path, format!("{EPISODES_HEADER}\n/env0,x,1,1,0,0,,,,\n")).unwrap();
        let err = read_episodes(&path).unwrap_err();
        assert!(err.contains("episodes.csv"), "{err}");
    }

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
        // windows.csv is cut by its end_step too.
        let w = |end: u64| {
            WindowRow {
                end_step: end,
                decisions: 5,
                warmup_share: 0.0,
                chosen_share: "1.0000".into(),
                mean_q: "-1.000".into(),
                q_gap: f64::NAN,
                shared_out_of_bound: "NaN".into(),
                shared_abs_z: "NaN".into(),
                clamped_share: "0.0000".into(),
                mean_log_pi: "-1.3000".into(),
            }
            .to_line()
        };
        let windows = dir.path().join("windows.csv");
        std::fs::write(&windows, format!("{WINDOWS_HEADER}\n{}{}", w(5), w(10)))?;
        trim_to_step(dir.path(), 7)?;
        let kept = read_windows(&windows).map_err(std::io::Error::other)?;
        assert_eq!(kept.iter().map(|r| r.end_step).collect::<Vec<_>>(), vec![5]);
        assert!(kept[0].q_gap.is_nan() && kept[0].mean_log_pi == "-1.3000");
        // The header is the row type's field names, in order.
        let mut header = csv::Writer::from_writer(Vec::new());
        header.serialize(&kept[0]).map_err(std::io::Error::other)?;
        let header = String::from_utf8(header.into_inner().map_err(std::io::Error::other)?)
            .map_err(std::io::Error::other)?;
        assert_eq!(header.lines().next(), Some(WINDOWS_HEADER));
        let empty = tempfile::tempdir()?;
        assert_eq!(trim_to_step(empty.path(), 0)?, (0, 0));
        Ok(())
    }

    #[test]
    fn a_csv_row_that_cannot_be_written_is_a_message_naming_the_file() {
        let path = std::path::PathBuf::from("/dev/full");
        let Ok(file) = std::fs::OpenOptions::new().append(true).open(&path) else {
            return; // no /dev/full on this system
        };
        let mut csv = CsvLog { file, path };
        let err = csv.append("a,b\n").unwrap_err();
        assert!(
            err.contains("/dev/full") && err.contains("cannot write"),
            "{err}"
        );
        // And opening one there fails with the same naming, never a panic.
        let err = CsvLog::open(std::path::Path::new("/dev/full"), "h").err();
        assert!(err.is_some());
    }
}
