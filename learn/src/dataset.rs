//! Demonstration data sets: what pre-processing writes and training reads.
//!
//! A data set is a directory with one CSV per demonstration and a
//! `dataset.json` summary (layouts in `docs/learn.md`).

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The effector state at one time step: what a policy reads and predicts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// Effector position relative to the motion start, metres.
    pub position_m: Vector3<f64>,
    /// Effector orientation in the capture frame.
    pub orientation: UnitQuaternion<f64>,
    /// Gripper signal: 0 holding, 1 released (a policy's output may lie between).
    pub release: f64,
}

/// One demonstration: states at a constant rate, and the throw target.
#[derive(Debug, Clone, PartialEq)]
pub struct Demonstration {
    /// Name (file stem).
    pub name: String,
    /// Sampling rate, Hz.
    pub rate_hz: f64,
    /// Where the bottle landed (extrapolated), relative to the motion start, metres.
    pub target_m: Vector3<f64>,
    /// States, one per sample.
    pub states: Vec<State>,
}

/// Summary entry of one demonstration in `dataset.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoSummary {
    /// Demonstration name.
    pub name: String,
    /// CSV file, relative to the data-set directory.
    pub file: String,
    /// The recording it came from.
    pub source: String,
    /// Capture time of the first kept sample, seconds.
    pub start_time_s: f64,
    /// Number of samples.
    pub samples: usize,
    /// First sample with the release signal set.
    pub release_sample: usize,
    /// Target relative to the motion start, metres.
    pub target_m: [f64; 3],
    /// Motion start in the capture frame (subtracted from positions), metres.
    pub origin_m: [f64; 3],
}

/// A split window that did not become a demonstration, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rejection {
    /// The recording.
    pub source: String,
    /// Capture time of the window start, seconds.
    pub start_time_s: f64,
    /// The reason.
    pub reason: String,
}

/// `dataset.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetSummary {
    /// Sampling rate of every demonstration, Hz.
    pub rate_hz: f64,
    /// The pre-processing constants used.
    pub config: crate::preprocess::PreprocessConfig,
    /// Demonstrations written.
    pub demos: Vec<DemoSummary>,
    /// Windows rejected.
    pub rejected: Vec<Rejection>,
}

/// Why a data set or demonstration file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// File system error.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Malformed demonstration CSV.
    #[error("{path}:{line}: {reason}")]
    Parse {
        /// File.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// Malformed `dataset.json`.
    #[error("{path}: {source}")]
    Json {
        /// File.
        path: PathBuf,
        /// Cause.
        source: serde_json::Error,
    },
    /// `dataset.json` parsed but disagrees with itself or its files.
    #[error("{path}: {reason}")]
    Invalid {
        /// `dataset.json`.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A data set without demonstrations.
    #[error("{path}: data set has no demonstrations")]
    Empty {
        /// Directory.
        path: PathBuf,
    },
}

/// Header of a demonstration CSV.
pub const DEMO_HEADER: &str = "sample,time_s,x,y,z,qx,qy,qz,qw,release,target_x,target_y,target_z";

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    }
}

impl Demonstration {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// True without samples.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// First sample whose release signal is at least 0.5.
    pub fn release_sample(&self) -> Option<usize> {
        self.states.iter().position(|s| s.release >= 0.5)
    }

    /// The demonstration as CSV text.
    pub fn to_csv(&self) -> String {
        let mut out = String::from(DEMO_HEADER);
        out.push('\n');
        for (i, s) in self.states.iter().enumerate() {
            let q = s.orientation.quaternion();
            let _ = writeln!(
                out,
                "{i},{:.4},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{},{:.6},{:.6},{:.6}",
                i as f64 / self.rate_hz,
                s.position_m.x,
                s.position_m.y,
                s.position_m.z,
                q.i,
                q.j,
                q.k,
                q.w,
                s.release,
                self.target_m.x,
                self.target_m.y,
                self.target_m.z
            );
        }
        out
    }

    /// Parses a demonstration CSV (`path` names the source in errors).
    pub fn parse_csv(
        path: &Path,
        name: &str,
        rate_hz: f64,
        text: &str,
    ) -> Result<Self, DatasetError> {
        let err = |line: usize, reason: String| DatasetError::Parse {
            path: path.to_path_buf(),
            line,
            reason,
        };
        let mut lines = text.lines().enumerate();
        match lines.next() {
            Some((_, h)) if h.trim() == DEMO_HEADER => {}
            Some((_, h)) => {
                return Err(err(
                    1,
                    format!("expected header `{DEMO_HEADER}`, found `{h}`"),
                ))
            }
            None => return Err(err(1, "empty file".into())),
        }
        let columns: Vec<&str> = DEMO_HEADER.split(',').collect();
        let mut states = Vec::new();
        let mut target: Option<Vector3<f64>> = None;
        for (i, l) in lines {
            let line = i + 1;
            if l.trim().is_empty() {
                continue;
            }
            let f: Vec<&str> = l.split(',').collect();
            if f.len() != columns.len() {
                return Err(err(
                    line,
                    format!("expected {} fields, found {}", columns.len(), f.len()),
                ));
            }
            let mut v = [0.0; 13];
            for (k, slot) in v.iter_mut().enumerate() {
                *slot = f[k]
                    .trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| {
                        err(
                            line,
                            format!("column `{}` is not a finite number: `{}`", columns[k], f[k]),
                        )
                    })?;
            }
            let q = Quaternion::new(v[8], v[5], v[6], v[7]);
            if q.norm() < 1e-9 {
                return Err(err(line, "orientation quaternion has zero norm".into()));
            }
            if !(0.0..=1.0).contains(&v[9]) {
                return Err(err(line, format!("release {} must lie in [0, 1]", v[9])));
            }
            let row_target = Vector3::new(v[10], v[11], v[12]);
            if let Some(t) = target {
                if (row_target - t).norm() > 1e-6 {
                    return Err(err(
                        line,
                        "the target changes within the demonstration".into(),
                    ));
                }
            }
            states.push(State {
                position_m: Vector3::new(v[2], v[3], v[4]),
                orientation: UnitQuaternion::from_quaternion(q),
                release: v[9],
            });
            target.get_or_insert(row_target);
        }
        let target_m = target.ok_or_else(|| err(2, "no samples".into()))?;
        Ok(Self {
            name: name.to_string(),
            rate_hz,
            target_m,
            states,
        })
    }
}

/// A data set loaded in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// The summary.
    pub summary: DatasetSummary,
    /// Demonstrations, in summary order.
    pub demos: Vec<Demonstration>,
}

/// Whether `dir` exists as an empty folder (`Ok(false)`: it does not exist);
/// an error when it holds files or is not a folder. Every learning command
/// that writes a folder checks its output with this, before any work.
pub fn fresh_output(dir: &Path) -> std::io::Result<bool> {
    match std::fs::read_dir(dir) {
        Ok(mut entries) => match entries.next() {
            None => Ok(true),
            Some(_) => Err(std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                "the output folder is not empty (choose a new one)",
            )),
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
        Err(e) => Err(e),
    }
}

impl Dataset {
    /// Writes `dataset.json` and one CSV per demonstration into `dir`,
    /// which must not exist or be empty (another data set's files would
    /// mix with these). All or nothing: when a write fails, the files
    /// already written are removed again, and `dir` too if this created it.
    pub fn write(&self, dir: &Path) -> Result<(), DatasetError> {
        let existed = fresh_output(dir).map_err(io(dir))?;
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let mut written = Vec::new();
        let result = self.write_files(dir, &mut written);
        if result.is_err() {
            // Best effort: the error that stopped the writing is what matters.
            for path in &written {
                let _ = std::fs::remove_file(path);
            }
            if !existed {
                let _ = std::fs::remove_dir(dir);
            }
        }
        result
    }

    fn write_files(&self, dir: &Path, written: &mut Vec<PathBuf>) -> Result<(), DatasetError> {
        let json_path = dir.join("dataset.json");
        let json =
            serde_json::to_string_pretty(&self.summary).map_err(|source| DatasetError::Json {
                path: json_path.clone(),
                source,
            })?;
        for (d, s) in self.demos.iter().zip(&self.summary.demos) {
            let path = dir.join(&s.file);
            std::fs::write(&path, d.to_csv()).map_err(io(&path))?;
            written.push(path);
        }
        std::fs::write(&json_path, json).map_err(io(&json_path))?;
        written.push(json_path);
        Ok(())
    }

    /// Reads a data set directory.
    pub fn read(dir: &Path) -> Result<Self, DatasetError> {
        let path = dir.join("dataset.json");
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        let summary: DatasetSummary =
            serde_json::from_str(&text).map_err(|source| DatasetError::Json {
                path: path.clone(),
                source,
            })?;
        if summary.demos.is_empty() {
            return Err(DatasetError::Empty {
                path: dir.to_path_buf(),
            });
        }
        let invalid = |reason: String| DatasetError::Invalid {
            path: path.clone(),
            reason,
        };
        if !(summary.rate_hz.is_finite() && (1.0..=100_000.0).contains(&summary.rate_hz)) {
            return Err(invalid(format!(
                "rate_hz {:?} must be 1..=100000",
                summary.rate_hz
            )));
        }
        let mut names = std::collections::HashSet::new();
        for s in &summary.demos {
            if !names.insert(s.name.as_str()) {
                return Err(invalid(format!(
                    "demonstration `{}` is listed twice",
                    s.name
                )));
            }
        }
        let mut demos = Vec::with_capacity(summary.demos.len());
        for s in &summary.demos {
            let p = dir.join(&s.file);
            let text = std::fs::read_to_string(&p).map_err(io(&p))?;
            let d = Demonstration::parse_csv(&p, &s.name, summary.rate_hz, &text)?;
            if d.len() != s.samples {
                return Err(invalid(format!(
                    "`{}` lists {} samples, its file {} holds {}",
                    s.name,
                    s.samples,
                    p.display(),
                    d.len()
                )));
            }
            demos.push(d);
        }
        Ok(Self { summary, demos })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demonstration_csv_round_trips_and_errors_name_the_line() {
        let d = Demonstration {
            name: "demo_000".into(),
            rate_hz: 100.0,
            target_m: Vector3::new(1.6, 0.15, -1.0),
            states: (0..3)
                .map(|i| State {
                    position_m: Vector3::new(i as f64 * 0.1, 0.0, 0.0),
                    orientation: UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3),
                    release: if i == 2 { 1.0 } else { 0.0 },
                })
                .collect(),
        };
        let p = Path::new("demo_000.csv");
        let back = Demonstration::parse_csv(p, "demo_000", 100.0, &d.to_csv()).unwrap();
        assert_eq!(back.len(), 3);
        assert_eq!(back.release_sample(), Some(2));
        assert!((back.target_m - d.target_m).norm() < 1e-9);
        assert!(
            back.states[1]
                .orientation
                .angle_to(&d.states[1].orientation)
                < 1e-5
        );
        let broken = d.to_csv().replace("0.100000", "x");
        let e = Demonstration::parse_csv(p, "demo_000", 100.0, &broken).unwrap_err();
        assert_eq!(
            e.to_string(),
            "demo_000.csv:3: column `x` is not a finite number: `x`"
        );
    }

    fn two_demo_set(second_file: &str) -> Dataset {
        let demo = |name: &str| Demonstration {
            name: name.into(),
            rate_hz: 100.0,
            target_m: Vector3::new(1.6, 0.15, -1.0),
            states: (0..3)
                .map(|i| State {
                    position_m: Vector3::new(i as f64 * 0.1, 0.0, 0.0),
                    orientation: UnitQuaternion::identity(),
                    release: if i == 2 { 1.0 } else { 0.0 },
                })
                .collect(),
        };
        let summary = |name: &str, file: &str| DemoSummary {
            name: name.into(),
            file: file.into(),
            source: "s.csv".into(),
            start_time_s: 0.0,
            samples: 3,
            release_sample: 2,
            target_m: [1.6, 0.15, -1.0],
            origin_m: [0.0; 3],
        };
        Dataset {
            summary: DatasetSummary {
                rate_hz: 100.0,
                config: crate::preprocess::PreprocessConfig::default(),
                demos: vec![
                    summary("demo_000", "demo_000.csv"),
                    summary("demo_001", second_file),
                ],
                rejected: Vec::new(),
            },
            demos: vec![demo("demo_000"), demo("demo_001")],
        }
    }

    #[test]
    fn a_data_set_is_written_whole_into_a_new_or_empty_folder_only() {
        let root = std::env::temp_dir().join(format!("ballista-ds-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let out = root.join("ds");
        two_demo_set("demo_001.csv").write(&out).unwrap();
        assert_eq!(Dataset::read(&out).unwrap().demos.len(), 2);
        // A second data set does not mix into the first.
        let e = two_demo_set("demo_001.csv").write(&out).unwrap_err();
        assert!(e.to_string().contains("not empty"), "{e}");
        // A write that fails half-way (the second file cannot be created)
        // leaves nothing behind.
        let broken = root.join("broken");
        assert!(two_demo_set("missing/demo_001.csv").write(&broken).is_err());
        assert!(!broken.exists());
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn a_data_set_that_disagrees_with_itself_is_refused_naming_what() {
        let root = std::env::temp_dir().join(format!("ballista-ds-bad-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let write = |name: &str, edit: &dyn Fn(&mut serde_json::Value)| {
            let dir = root.join(name);
            two_demo_set("demo_001.csv").write(&dir).unwrap();
            let path = dir.join("dataset.json");
            let mut v: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
            edit(&mut v);
            std::fs::write(&path, v.to_string()).unwrap();
            Dataset::read(&dir).unwrap_err().to_string()
        };
        let e = write("rate", &|v| v["rate_hz"] = serde_json::json!(0.0));
        assert!(e.contains("rate_hz 0.0 must be"), "{e}");
        let e = write("twice", &|v| {
            v["demos"][1]["name"] = serde_json::json!("demo_000")
        });
        assert!(e.contains("`demo_000` is listed twice"), "{e}");
        let e = write("samples", &|v| {
            v["demos"][0]["samples"] = serde_json::json!(5)
        });
        assert!(
            e.contains("lists 5 samples") && e.contains("holds 3"),
            "{e}"
        );
        // Inside a demonstration CSV: a release outside [0, 1], a target that moves.
        let csv = two_demo_set("x").demos[0].to_csv();
        // The CSV with one cell (line index, column) replaced, parsed.
        let parse_with = |row: usize, column: usize, value: &str| {
            let mut lines: Vec<String> = csv.lines().map(String::from).collect();
            let mut f: Vec<String> = lines[row].split(',').map(String::from).collect();
            f[column] = value.into();
            lines[row] = f.join(",");
            Demonstration::parse_csv(Path::new("d.csv"), "d", 100.0, &lines.join("\n"))
                .unwrap_err()
                .to_string()
        };
        let e = parse_with(2, 9, "5");
        assert!(e.contains("d.csv:3: release 5 must lie in [0, 1]"), "{e}");
        let e = parse_with(3, 10, "9");
        assert!(e.contains("d.csv:4: the target changes"), "{e}");
        std::fs::remove_dir_all(&root).unwrap();
    }
}
