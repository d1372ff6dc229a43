//! Motion-capture recordings: timestamped single-body pose observations.
//!
//! Two layouts are read (see `docs/learn.md`):
//! - the *raw observation CSV*, one row per observation as the tracking
//!   software streams it (`time_s,body,x,y,z,qx,qy,qz,qw`), bursty and
//!   irregular, bodies interleaved;
//! - OptiTrack Motive's CSV export (one row per frame, a column group per
//!   rigid body, blank cells where a body was not tracked).
//!
//! Both become a [`Recording`]: observations sorted by time.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One pose observation of one tracked rigid body, in the capture frame (z up).
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Capture time in seconds.
    pub time_s: f64,
    /// Rigid-body name as defined in the tracking software.
    pub body: String,
    /// Position of the body in the capture frame, metres.
    pub position_m: Vector3<f64>,
    /// Orientation of the body in the capture frame.
    pub orientation: UnitQuaternion<f64>,
}

/// A recording session: observations sorted by time (stable, so bursts keep their order).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recording {
    /// Where the observations came from (file name), for messages.
    pub source: String,
    /// The observations, non-decreasing in `time_s`.
    pub observations: Vec<Observation>,
}

/// Why a recording could not be read. Every variant names the file and, where
/// it applies, the 1-based line.
#[derive(Debug, thiserror::Error)]
pub enum MocapError {
    /// The file could not be opened or read.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The header row is not what the layout requires.
    #[error("{path}:{line}: expected header `{expected}`, found `{found}`")]
    Header {
        /// File.
        path: PathBuf,
        /// Line.
        line: usize,
        /// Expected header.
        expected: String,
        /// Header found.
        found: String,
    },
    /// A row has the wrong number of fields.
    #[error("{path}:{line}: expected {expected} fields, found {found}")]
    FieldCount {
        /// File.
        path: PathBuf,
        /// Line.
        line: usize,
        /// Fields expected.
        expected: usize,
        /// Fields found.
        found: usize,
    },
    /// A field is not a finite number.
    #[error("{path}:{line}: column `{column}` is not a finite number: `{value}`")]
    Number {
        /// File.
        path: PathBuf,
        /// Line.
        line: usize,
        /// Column name.
        column: String,
        /// Offending text.
        value: String,
    },
    /// A position coordinate beyond any capture volume.
    #[error("{path}:{line}: column `{column}` holds {value:?} m, beyond ±{MAX_POSITION_M} m")]
    Position {
        /// File.
        path: PathBuf,
        /// Line.
        line: usize,
        /// Column name.
        column: String,
        /// The coordinate, metres.
        value: f64,
    },
    /// A row without a body name.
    #[error("{path}:{line}: empty body name")]
    EmptyBody {
        /// File.
        path: PathBuf,
        /// Line.
        line: usize,
    },
    /// The quaternion has (near) zero norm.
    #[error("{path}:{line}: orientation quaternion has zero norm")]
    ZeroQuaternion {
        /// File.
        path: PathBuf,
        /// Line.
        line: usize,
    },
    /// The Motive export is not laid out as expected (missing header rows, not
    /// quaternions, unknown units).
    #[error("{path}:{line}: Motive layout: {reason}")]
    Motive {
        /// File.
        path: PathBuf,
        /// Line.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// The file holds no observation.
    #[error("{path}: no observations")]
    Empty {
        /// File.
        path: PathBuf,
    },
}

/// The header of the raw observation CSV.
pub const RAW_HEADER: &str = "time_s,body,x,y,z,qx,qy,qz,qw";

fn number(path: &Path, line: usize, column: &str, text: &str) -> Result<f64, MocapError> {
    let value: f64 = text.trim().parse().map_err(|_| MocapError::Number {
        path: path.to_path_buf(),
        line,
        column: column.to_string(),
        value: text.to_string(),
    })?;
    if !value.is_finite() {
        return Err(MocapError::Number {
            path: path.to_path_buf(),
            line,
            column: column.to_string(),
            value: text.to_string(),
        });
    }
    Ok(value)
}

/// Largest position coordinate a recording may hold, metres: any capture
/// volume fits inside; beyond it a value is a corrupt or mistyped cell.
pub const MAX_POSITION_M: f64 = 1000.0;

/// Refuses a position beyond ±[`MAX_POSITION_M`], naming its column.
fn position(
    path: &Path,
    line: usize,
    columns: [&str; 3],
    p_m: Vector3<f64>,
) -> Result<Vector3<f64>, MocapError> {
    match p_m.iter().position(|v| v.abs() > MAX_POSITION_M) {
        None => Ok(p_m),
        Some(k) => Err(MocapError::Position {
            path: path.to_path_buf(),
            line,
            column: columns[k].to_string(),
            value: p_m[k],
        }),
    }
}

fn unit_quaternion(
    path: &Path,
    line: usize,
    [x, y, z, w]: [f64; 4],
) -> Result<UnitQuaternion<f64>, MocapError> {
    let q = Quaternion::new(w, x, y, z);
    if q.norm() < 1e-9 {
        return Err(MocapError::ZeroQuaternion {
            path: path.to_path_buf(),
            line,
        });
    }
    Ok(UnitQuaternion::from_quaternion(q))
}

fn read_text(path: &Path) -> Result<String, MocapError> {
    std::fs::read_to_string(path).map_err(|source| MocapError::Io {
        path: path.to_path_buf(),
        source,
    })
}

impl Recording {
    /// Builds a recording, sorting the observations by time (stable).
    pub fn new(source: impl Into<String>, mut observations: Vec<Observation>) -> Self {
        observations.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
        Self {
            source: source.into(),
            observations,
        }
    }

    /// Names of the bodies observed, in order of first appearance.
    pub fn bodies(&self) -> Vec<String> {
        let mut names: Vec<String> = Vec::new();
        for o in &self.observations {
            if !names.iter().any(|n| n == &o.body) {
                names.push(o.body.clone());
            }
        }
        names
    }

    /// Parses the raw observation CSV text (`path` only names the source in errors).
    pub fn parse_raw(path: &Path, text: &str) -> Result<Self, MocapError> {
        // Spreadsheet programs often save UTF-8 with a byte-order mark.
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines = text.lines().enumerate();
        let header = loop {
            match lines.next() {
                Some((_, l)) if l.trim().is_empty() => continue,
                Some((i, l)) => break (i + 1, l.trim()),
                None => {
                    return Err(MocapError::Empty {
                        path: path.to_path_buf(),
                    })
                }
            }
        };
        let normalised: String = header
            .1
            .split(',')
            .map(str::trim)
            .collect::<Vec<_>>()
            .join(",");
        if normalised != RAW_HEADER {
            return Err(MocapError::Header {
                path: path.to_path_buf(),
                line: header.0,
                expected: RAW_HEADER.to_string(),
                found: header.1.to_string(),
            });
        }
        let columns: Vec<&str> = RAW_HEADER.split(',').collect();
        let mut observations = Vec::new();
        for (i, l) in lines {
            let line = i + 1;
            if l.trim().is_empty() {
                continue;
            }
            let fields: Vec<&str> = l.split(',').collect();
            if fields.len() != columns.len() {
                return Err(MocapError::FieldCount {
                    path: path.to_path_buf(),
                    line,
                    expected: columns.len(),
                    found: fields.len(),
                });
            }
            let time_s = number(path, line, columns[0], fields[0])?;
            let body = fields[1].trim().to_string();
            if body.is_empty() {
                return Err(MocapError::EmptyBody {
                    path: path.to_path_buf(),
                    line,
                });
            }
            let mut v = [0.0; 7];
            for (k, slot) in v.iter_mut().enumerate() {
                *slot = number(path, line, columns[k + 2], fields[k + 2])?;
            }
            let position_m = position(
                path,
                line,
                [columns[2], columns[3], columns[4]],
                Vector3::new(v[0], v[1], v[2]),
            )?;
            observations.push(Observation {
                time_s,
                body,
                position_m,
                orientation: unit_quaternion(path, line, [v[3], v[4], v[5], v[6]])?,
            });
        }
        if observations.is_empty() {
            return Err(MocapError::Empty {
                path: path.to_path_buf(),
            });
        }
        Ok(Self::new(path.display().to_string(), observations))
    }

    /// Reads a raw observation CSV file.
    pub fn read_raw(path: &Path) -> Result<Self, MocapError> {
        Self::parse_raw(path, &read_text(path)?)
    }

    /// Renders the recording as raw observation CSV text.
    pub fn to_raw_csv(&self) -> String {
        let mut out = String::with_capacity(self.observations.len() * 80);
        out.push_str(RAW_HEADER);
        out.push('\n');
        for o in &self.observations {
            let q = o.orientation.quaternion();
            let _ = writeln!(
                out,
                "{:.6},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}",
                o.time_s,
                o.body,
                o.position_m.x,
                o.position_m.y,
                o.position_m.z,
                q.i,
                q.j,
                q.k,
                q.w
            );
        }
        out
    }

    /// Reads a file, choosing the layout from its first line: Motive exports
    /// start with `Format Version`, everything else is read as raw CSV.
    pub fn read_any(path: &Path, motive_up: UpAxis) -> Result<Self, MocapError> {
        let text = read_text(path)?;
        if text
            .trim_start_matches('\u{feff}')
            .trim_start()
            .starts_with("Format Version")
        {
            Self::parse_motive(path, &text, motive_up)
        } else {
            Self::parse_raw(path, &text)
        }
    }
}

/// The vertical axis of a Motive export. Motive's default is y up; Ballista
/// works z up, so y-up data is rotated by +90° about x on import.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum UpAxis {
    /// Motive default: y up (converted to z up).
    #[default]
    Y,
    /// Already z up (no conversion).
    Z,
}

impl UpAxis {
    /// Rotation taking capture-frame coordinates to Ballista's z-up frame.
    #[allow(non_snake_case)] // frame names: zup_R_capture maps capture to z-up
    pub fn zup_R_capture(self) -> UnitQuaternion<f64> {
        match self {
            UpAxis::Y => {
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2)
            }
            UpAxis::Z => UnitQuaternion::identity(),
        }
    }
}

/// One rigid-body column group of a Motive export.
#[derive(Debug, Default, Clone)]
struct MotiveBody {
    name: String,
    /// Column of rotation X, Y, Z, W.
    rotation: [Option<usize>; 4],
    /// Column of position X, Y, Z.
    position: [Option<usize>; 3],
}

impl Recording {
    /// Parses an OptiTrack Motive CSV export (rigid bodies, quaternion rotation).
    ///
    /// Layout: line 1 `Format Version,…,Rotation Type,Quaternion,…,Length
    /// Units,Meters,…`; then rows labelled `Type`, `Name`, `ID` in column 2;
    /// a category row (`Rotation`/`Position`); the column header row starting
    /// `Frame,Time (Seconds),X,Y,Z,W,…`; then one row per frame. Blank cells
    /// mean the body was not tracked in that frame and yield no observation.
    /// Marker and non-rigid-body columns are ignored.
    #[allow(non_snake_case)] // frame names in identifiers
    pub fn parse_motive(path: &Path, text: &str, up: UpAxis) -> Result<Self, MocapError> {
        // Spreadsheet programs often save UTF-8 with a byte-order mark.
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let err = |line: usize, reason: String| MocapError::Motive {
            path: path.to_path_buf(),
            line,
            reason,
        };
        let rows: Vec<Vec<&str>> = text
            .lines()
            .map(|l| l.split(',').map(str::trim).collect())
            .collect();
        let meta = rows.first().ok_or_else(|| MocapError::Empty {
            path: path.to_path_buf(),
        })?;
        let meta_value = |key: &str| {
            meta.iter()
                .position(|c| c.eq_ignore_ascii_case(key))
                .and_then(|i| meta.get(i + 1))
                .copied()
        };
        if let Some(kind) = meta_value("Rotation Type") {
            if !kind.eq_ignore_ascii_case("Quaternion") {
                return Err(err(
                    1,
                    format!("rotation type `{kind}`, only Quaternion is supported"),
                ));
            }
        }
        let scale_m = match meta_value("Length Units") {
            None => 1.0,
            Some(u) if u.eq_ignore_ascii_case("Meters") => 1.0,
            Some(u) if u.eq_ignore_ascii_case("Centimeters") => 0.01,
            Some(u) if u.eq_ignore_ascii_case("Millimeters") => 0.001,
            Some(u) => return Err(err(1, format!("unknown length units `{u}`"))),
        };
        let labelled = |label: &str| {
            rows.iter()
                .position(|r| r.get(1).is_some_and(|c| c.eq_ignore_ascii_case(label)))
        };
        let type_row = labelled("Type").ok_or_else(|| err(2, "no `Type` row".into()))?;
        let name_row = labelled("Name").ok_or_else(|| err(3, "no `Name` row".into()))?;
        let header_row = rows
            .iter()
            .position(|r| r.first().is_some_and(|c| c.eq_ignore_ascii_case("Frame")))
            .ok_or_else(|| err(1, "no `Frame,Time (Seconds),…` header row".into()))?;
        if header_row == 0 || header_row <= name_row {
            return Err(err(
                header_row + 1,
                "header row must follow the Name row".into(),
            ));
        }
        let category_row = header_row - 1;
        if rows[header_row]
            .get(1)
            .is_none_or(|c| !c.to_ascii_lowercase().starts_with("time"))
        {
            return Err(err(
                header_row + 1,
                "second column must be `Time (Seconds)`".into(),
            ));
        }
        let mut bodies: Vec<MotiveBody> = Vec::new();
        let width = rows[header_row].len();
        for col in 2..width {
            let kind = rows[type_row].get(col).copied().unwrap_or("");
            if !kind.eq_ignore_ascii_case("Rigid Body") {
                continue;
            }
            let name = rows[name_row].get(col).copied().unwrap_or("");
            let category = rows[category_row].get(col).copied().unwrap_or("");
            let axis = rows[header_row].get(col).copied().unwrap_or("");
            let body = match bodies.iter_mut().position(|b| b.name == name) {
                Some(i) => &mut bodies[i],
                None => {
                    bodies.push(MotiveBody {
                        name: name.to_string(),
                        ..Default::default()
                    });
                    bodies.last_mut().expect("just pushed")
                }
            };
            let axis_index = ["X", "Y", "Z", "W"]
                .iter()
                .position(|a| a.eq_ignore_ascii_case(axis));
            match (category.to_ascii_lowercase().as_str(), axis_index) {
                ("rotation", Some(i)) => body.rotation[i] = Some(col),
                ("position", Some(i)) if i < 3 => body.position[i] = Some(col),
                _ => {}
            }
        }
        bodies.retain(|b| {
            b.rotation.iter().all(Option::is_some) && b.position.iter().all(Option::is_some)
        });
        if bodies.is_empty() {
            return Err(err(
                type_row + 1,
                "no rigid body with quaternion rotation and position columns".into(),
            ));
        }
        let zup_R_capture = up.zup_R_capture();
        let mut observations = Vec::new();
        for (i, row) in rows.iter().enumerate().skip(header_row + 1) {
            let line = i + 1;
            if row.iter().all(|c| c.is_empty()) {
                continue;
            }
            // Motive writes every cell of a frame, empty ones for dropouts:
            // a shorter or longer row is a cut-off or corrupt line.
            if row.len() != width {
                return Err(err(
                    line,
                    format!("{} cells, the header has {width}", row.len()),
                ));
            }
            let time_s = number(
                path,
                line,
                "Time (Seconds)",
                row.get(1).copied().unwrap_or(""),
            )?;
            for b in &bodies {
                let cells: Vec<&str> = b
                    .rotation
                    .iter()
                    .chain(b.position.iter())
                    .map(|c| row.get(c.expect("retained")).copied().unwrap_or(""))
                    .collect();
                if cells.iter().all(|c| c.is_empty()) {
                    continue; // Not tracked in this frame: a dropout.
                }
                let names = [
                    "rotation X",
                    "rotation Y",
                    "rotation Z",
                    "rotation W",
                    "position X",
                    "position Y",
                    "position Z",
                ];
                let mut v = [0.0; 7];
                for k in 0..7 {
                    v[k] = number(path, line, &format!("{} {}", b.name, names[k]), cells[k])?;
                }
                let orientation = unit_quaternion(path, line, [v[0], v[1], v[2], v[3]])?;
                let position = position(
                    path,
                    line,
                    ["position X", "position Y", "position Z"],
                    Vector3::new(v[4], v[5], v[6]) * scale_m,
                )?;
                observations.push(Observation {
                    time_s,
                    body: b.name.clone(),
                    position_m: zup_R_capture * position,
                    orientation: zup_R_capture * orientation,
                });
            }
        }
        if observations.is_empty() {
            return Err(MocapError::Empty {
                path: path.to_path_buf(),
            });
        }
        Ok(Self::new(path.display().to_string(), observations))
    }

    /// Renders frame-synchronous observations as a Motive CSV export (z up,
    /// metres, quaternions). Frames are the distinct observation times; bodies
    /// not observed at a frame get blank cells.
    pub fn to_motive_csv(&self, take_name: &str, frame_rate_hz: f64) -> String {
        let bodies = self.bodies();
        let mut times: Vec<f64> = self.observations.iter().map(|o| o.time_s).collect();
        times.dedup();
        let mut out = String::new();
        let _ = writeln!(
            out,
            "Format Version,1.23,Take Name,{take_name},Capture Frame Rate,{frame_rate_hz:.6},Export Frame Rate,{frame_rate_hz:.6},Total Exported Frames,{},Rotation Type,Quaternion,Length Units,Meters,Coordinate Space,Global",
            times.len()
        );
        out.push('\n');
        let group = |f: &dyn Fn(&str, usize) -> String| {
            let mut s = String::new();
            for b in &bodies {
                for k in 0..7 {
                    s.push(',');
                    s.push_str(&f(b, k));
                }
            }
            s
        };
        let _ = writeln!(out, ",Type{}", group(&|_, _| "Rigid Body".into()));
        let _ = writeln!(out, ",Name{}", group(&|b, _| b.to_string()));
        let _ = writeln!(
            out,
            ",ID{}",
            group(&|b, _| (bodies.iter().position(|n| n == b).unwrap_or(0) + 1).to_string())
        );
        let _ = writeln!(
            out,
            ",{}",
            group(&|_, k| if k < 4 {
                "Rotation".into()
            } else {
                "Position".into()
            })
        );
        let _ = writeln!(
            out,
            "Frame,Time (Seconds){}",
            group(&|_, k| ["X", "Y", "Z", "W", "X", "Y", "Z"][k].into())
        );
        let mut at = 0;
        for &t in &times {
            let frame = (t * frame_rate_hz).round() as i64;
            let mut cells = vec![String::new(); bodies.len() * 7];
            while at < self.observations.len() && self.observations[at].time_s == t {
                let o = &self.observations[at];
                let b = bodies.iter().position(|n| n == &o.body).expect("listed");
                let q = o.orientation.quaternion();
                let v = [
                    q.i,
                    q.j,
                    q.k,
                    q.w,
                    o.position_m.x,
                    o.position_m.y,
                    o.position_m.z,
                ];
                for k in 0..7 {
                    cells[b * 7 + k] = format!("{:.6}", v[k]);
                }
                at += 1;
            }
            let _ = writeln!(out, "{frame},{t:.6},{}", cells.join(","));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> &'static Path {
        Path::new("session.csv")
    }

    #[test]
    fn raw_csv_round_trips_and_sorts_by_time() {
        let text = "time_s,body,x,y,z,qx,qy,qz,qw\n\
                    0.020,Bottle,1,2,3,0,0,0,1\n\
                    0.010,Effector,0.5,0,1,0,0,0.7071068,0.7071068\n";
        let rec = Recording::parse_raw(p(), text).unwrap();
        assert_eq!(rec.observations.len(), 2);
        assert_eq!(rec.observations[0].body, "Effector");
        assert!(
            (rec.observations[0].orientation.angle() - std::f64::consts::FRAC_PI_2).abs() < 1e-6
        );
        let again = Recording::parse_raw(p(), &rec.to_raw_csv()).unwrap();
        assert_eq!(again.observations.len(), 2);
        assert!((again.observations[1].position_m - Vector3::new(1.0, 2.0, 3.0)).norm() < 1e-9);
    }

    #[test]
    fn a_byte_order_mark_before_the_header_is_ignored() {
        let text = "\u{feff}time_s,body,x,y,z,qx,qy,qz,qw\n0.0,E,0,0,0,0,0,0,1\n";
        assert_eq!(
            Recording::parse_raw(p(), text).unwrap().observations.len(),
            1
        );
        let motive = format!("\u{feff}{MOTIVE}");
        assert!(Recording::parse_motive(p(), &motive, UpAxis::Y).is_ok());
    }

    #[test]
    fn a_position_beyond_any_capture_volume_names_line_and_column() {
        let text = "time_s,body,x,y,z,qx,qy,qz,qw\n0.0,E,0,0,0,0,0,0,1\n0.1,E,0,0,1e307,0,0,0,1\n";
        let e = Recording::parse_raw(p(), text).unwrap_err().to_string();
        assert!(
            e.contains(":3: column `z` holds 1e307 m, beyond ±1000 m"),
            "{e}"
        );
    }

    #[test]
    fn malformed_rows_name_file_and_line() {
        let text = "time_s,body,x,y,z,qx,qy,qz,qw\n0.0,E,0,0,0,0,0,0,1\n0.1,E,0,zero,0,0,0,0,1\n";
        let e = Recording::parse_raw(p(), text).unwrap_err();
        assert_eq!(
            e.to_string(),
            "session.csv:3: column `y` is not a finite number: `zero`"
        );
        let short = "time_s,body,x,y,z,qx,qy,qz,qw\n0.0,E,0,0,0,0,0,1\n";
        assert!(matches!(
            Recording::parse_raw(p(), short),
            Err(MocapError::FieldCount {
                line: 2,
                expected: 9,
                found: 8,
                ..
            })
        ));
        let nan = "time_s,body,x,y,z,qx,qy,qz,qw\nNaN,E,0,0,0,0,0,0,1\n";
        assert!(matches!(
            Recording::parse_raw(p(), nan),
            Err(MocapError::Number { line: 2, .. })
        ));
        let zero_q = "time_s,body,x,y,z,qx,qy,qz,qw\n0,E,0,0,0,0,0,0,0\n";
        assert!(matches!(
            Recording::parse_raw(p(), zero_q),
            Err(MocapError::ZeroQuaternion { line: 2, .. })
        ));
        let no_body = "time_s,body,x,y,z,qx,qy,qz,qw\n0, ,0,0,0,0,0,0,1\n";
        assert!(matches!(
            Recording::parse_raw(p(), no_body),
            Err(MocapError::EmptyBody { line: 2, .. })
        ));
        let header = "t,body,x,y,z,qx,qy,qz,qw\n";
        assert!(matches!(
            Recording::parse_raw(p(), header),
            Err(MocapError::Header { line: 1, .. })
        ));
        assert!(matches!(
            Recording::parse_raw(p(), "time_s,body,x,y,z,qx,qy,qz,qw\n"),
            Err(MocapError::Empty { .. })
        ));
    }

    const MOTIVE: &str = "Format Version,1.23,Take Name,Take 1,Capture Frame Rate,120.000000,Rotation Type,Quaternion,Length Units,Millimeters,Coordinate Space,Global\n\
\n\
,Type,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Marker,Marker,Marker\n\
,Name,Effector,Effector,Effector,Effector,Effector,Effector,Effector,Effector,Effector:Marker1,Effector:Marker1,Effector:Marker1\n\
,ID,1,1,1,1,1,1,1,1,2,2,2\n\
,,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Mean Marker Error,Position,Position,Position\n\
Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,,X,Y,Z\n\
0,0.000000,0,0,0,1,100,1000,-200,0.0001,1,2,3\n\
1,0.008333,,,,,,,,,1,2,3\n\
2,0.016667,0,0,0,1,110,1000,-200,0.0001,1,2,3\n";

    #[test]
    fn motive_export_is_read_in_metres_z_up_and_skips_dropouts() {
        let rec = Recording::parse_motive(p(), MOTIVE, UpAxis::Y).unwrap();
        assert_eq!(rec.bodies(), vec!["Effector".to_string()]);
        assert_eq!(rec.observations.len(), 2, "the blank frame is a dropout");
        // Motive y up (1.0 m) becomes z up; Motive z (-0.2 m) becomes y = +0.2 m.
        let r = rec.observations[0].position_m;
        assert!((r - Vector3::new(0.1, 0.2, 1.0)).norm() < 1e-9, "{r}");
        assert!((rec.observations[1].time_s - 0.016667).abs() < 1e-9);
        let zup = Recording::parse_motive(p(), MOTIVE, UpAxis::Z).unwrap();
        assert!((zup.observations[0].position_m - Vector3::new(0.1, 1.0, -0.2)).norm() < 1e-9);
    }

    #[test]
    fn motive_errors_name_file_and_line() {
        let euler = MOTIVE.replace("Rotation Type,Quaternion", "Rotation Type,XYZ");
        let e = Recording::parse_motive(p(), &euler, UpAxis::Y).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("session.csv:1: Motive layout: rotation type"),
            "{e}"
        );
        // A row cut short (or with extra cells) is not a dropout.
        let cut = MOTIVE.replace("110,1000,-200,0.0001,1,2,3", "110,1000");
        let e = Recording::parse_motive(p(), &cut, UpAxis::Y).unwrap_err();
        assert!(
            e.to_string()
                .contains(":10: Motive layout: 8 cells, the header has 13"),
            "{e}"
        );
        let bad = MOTIVE.replace("110,1000", "110,abc");
        let e = Recording::parse_motive(p(), &bad, UpAxis::Y).unwrap_err();
        assert_eq!(
            e.to_string(),
            "session.csv:10: column `Effector position Y` is not a finite number: `abc`"
        );
    }

    #[test]
    fn motive_writer_round_trips() {
        let rec = Recording::parse_raw(
            p(),
            "time_s,body,x,y,z,qx,qy,qz,qw\n0,A,1,2,3,0,0,0,1\n0,B,4,5,6,0,0,0,1\n0.01,B,4,5,7,0,0,0,1\n",
        )
        .unwrap();
        let text = rec.to_motive_csv("t", 100.0);
        let back = Recording::parse_motive(p(), &text, UpAxis::Z).unwrap();
        assert_eq!(back.observations.len(), 3);
        assert_eq!(back.bodies(), vec!["A".to_string(), "B".to_string()]);
        assert!((back.observations[2].position_m.z - 7.0).abs() < 1e-9);
    }
}
