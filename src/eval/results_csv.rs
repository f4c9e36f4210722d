//! BOP19 results files (`docs/bop_challenge_2019.md` of bop_toolkit): one estimate per line,
//! `scene_id,im_id,obj_id,score,R,t,time`, `R` nine space-separated numbers (row-major), `t` three
//! (mm), `time` the seconds the method took for the whole image (`-1` when not reported), an
//! optional header line. bop_toolkit's `inout.load_bop_results` reads the same lines; this reader
//! also refuses what would make its scores meaningless, naming the line: a wrong field count, a
//! number that does not parse, NaN or infinity, a rotation that is not orthonormal with determinant
//! +1 within [`ROTATION_TOLERANCE`], and one image given two different times.

use crate::geometry::Pose;
use std::collections::BTreeMap;
use std::path::Path;

/// How far `RᵀR` may be from the identity (largest entry) and `det R` from 1: results printed with
/// six significant digits stay well inside it, a scaled or sheared matrix does not.
pub const ROTATION_TOLERANCE: f64 = 1e-3;

/// The header bop_toolkit writes and skips.
pub const HEADER: &str = "scene_id,im_id,obj_id,score,R,t,time";

/// One estimate of a results file.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    pub scene_id: u32,
    pub im_id: u32,
    pub obj_id: u32,
    pub score: f64,
    pub pose: Pose,
    pub time_s: f64,
    /// The 1-based line it came from, for messages.
    pub line: usize,
}

/// What is wrong with a results file, and where.
#[derive(Debug, thiserror::Error)]
pub enum ResultsError {
    #[error("{path}: cannot read: {error}")]
    Io { path: String, error: std::io::Error },
    #[error("{path}: line {line}: {message}")]
    Line {
        path: String,
        line: usize,
        message: String,
    },
}

/// Reads a results file (read whole; the file must be a regular file).
pub fn read_results(path: &Path) -> Result<Vec<Estimate>, ResultsError> {
    let text =
        crate::util::bounded_file::read_regular_text(path).map_err(|e| ResultsError::Io {
            path: path.display().to_string(),
            error: e,
        })?;
    parse_results(&text).map_err(|(line, message)| ResultsError::Line {
        path: path.display().to_string(),
        line,
        message,
    })
}

/// Parses the text of a results file; an error is `(line, message)`.
pub fn parse_results(text: &str) -> Result<Vec<Estimate>, (usize, String)> {
    let mut out = Vec::new();
    let mut times: BTreeMap<(u32, u32), (f64, usize)> = BTreeMap::new();
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let row = raw.trim_end_matches('\r');
        if (line == 1 && row.contains(HEADER)) || row.trim().is_empty() {
            continue;
        }
        let e = parse_row(row, line).map_err(|m| (line, m))?;
        match times.get(&(e.scene_id, e.im_id)) {
            Some(&(t, first)) if t != e.time_s => {
                return Err((
                    line,
                    format!(
                        "time {} differs from {} given for scene {} image {} on line {first}: \
                         `time` is the time for the whole image and must be the same on all its lines",
                        e.time_s, t, e.scene_id, e.im_id
                    ),
                ))
            }
            Some(_) => {}
            None => {
                times.insert((e.scene_id, e.im_id), (e.time_s, line));
            }
        }
        out.push(e);
    }
    Ok(out)
}

fn parse_row(row: &str, line: usize) -> Result<Estimate, String> {
    let fields: Vec<&str> = row.split(',').collect();
    if fields.len() != 7 {
        return Err(format!(
            "expected 7 comma-separated fields ({HEADER}), found {}",
            fields.len()
        ));
    }
    let id = |i: usize, name: &str| -> Result<u32, String> {
        fields[i].trim().parse::<u32>().map_err(|_| {
            format!(
                "{name} `{}` is not a non-negative integer",
                fields[i].trim()
            )
        })
    };
    let numbers = |i: usize, name: &str, n: usize| -> Result<Vec<f64>, String> {
        let v: Vec<f64> = fields[i]
            .split_whitespace()
            .map(|s| {
                s.parse::<f64>()
                    .map_err(|_| format!("{name}: `{s}` is not a number"))
            })
            .collect::<Result<_, _>>()?;
        if v.len() != n {
            return Err(format!("{name}: expected {n} numbers, found {}", v.len()));
        }
        if let Some(bad) = v.iter().find(|x| !x.is_finite()) {
            return Err(format!("{name}: {bad} is not a finite number"));
        }
        Ok(v)
    };
    let (scene_id, im_id, obj_id) = (id(0, "scene_id")?, id(1, "im_id")?, id(2, "obj_id")?);
    let score = numbers(3, "score", 1)?[0];
    let r = numbers(4, "R", 9)?;
    let t = numbers(5, "t", 3)?;
    let time_s = numbers(6, "time", 1)?[0];
    let r: [f64; 9] = r.try_into().expect("nine numbers");
    let pose = Pose::from_bop(&r, &[t[0], t[1], t[2]]);
    check_rotation(&pose.r)?;
    Ok(Estimate {
        scene_id,
        im_id,
        obj_id,
        score,
        pose,
        time_s,
        line,
    })
}

/// Whether `r` is a rotation within [`ROTATION_TOLERANCE`].
fn check_rotation(r: &glam::DMat3) -> Result<(), String> {
    let g = r.transpose() * *r - glam::DMat3::IDENTITY;
    let off = g.to_cols_array().iter().fold(0f64, |m, v| m.max(v.abs()));
    let det = r.determinant();
    if off > ROTATION_TOLERANCE || (det - 1.0).abs() > ROTATION_TOLERANCE {
        return Err(format!(
            "R is not a rotation: |RᵀR - I| = {off:.2e}, det R = {det:.6} (tolerance {ROTATION_TOLERANCE:e})"
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const I: &str = "1 0 0 0 1 0 0 0 1";

    #[test]
    fn reads_bop19_lines_with_and_without_a_header() {
        let text = format!(
            "{HEADER}\n48,1,2,0.9,{I},10 20 700,0.5\n48,1,5,0.3,0 -1 0 1 0 0 0 0 1,1 2 3,0.5\n"
        );
        let e = parse_results(&text).unwrap();
        assert_eq!(e.len(), 2);
        assert_eq!((e[0].scene_id, e[0].im_id, e[0].obj_id), (48, 1, 2));
        assert_eq!(e[0].pose.t, glam::DVec3::new(10.0, 20.0, 700.0));
        assert_eq!(e[1].line, 3);
        // Row-major: the first row of R is (0, -1, 0), so R maps x to y.
        let x = e[1].pose.r * glam::DVec3::X;
        assert!((x - glam::DVec3::Y).length() < 1e-12);
        assert_eq!(
            parse_results(&format!("1,2,3,1,{I},0 0 1,-1"))
                .unwrap()
                .len(),
            1
        );
    }

    /// Every refusal names the line and says what was expected.
    #[test]
    fn bad_lines_are_refused_with_their_line() {
        let ok = format!("1,1,1,0.5,{I},0 0 500,0.1");
        let cases = [
            (
                format!("{ok}\n1,1,1,0.5,{I},0 0 500"),
                2,
                "7 comma-separated",
            ),
            (format!("{ok}\n1,x,1,0.5,{I},0 0 500,0.1"), 2, "im_id `x`"),
            (format!("{ok}\n1,1,-3,0.5,{I},0 0 500,0.1"), 2, "obj_id"),
            (format!("1,1,1,NaN,{I},0 0 500,0.1"), 1, "score: NaN"),
            (format!("1,1,1,0.5,{I},0 inf 500,0.1"), 1, "t: inf"),
            (
                "1,1,1,0.5,1 0 0 0 1 0 0 0,0 0 500,0.1".to_string(),
                1,
                "R: expected 9",
            ),
            (
                "1,1,1,0.5,2 0 0 0 1 0 0 0 1,0 0 500,0.1".to_string(),
                1,
                "not a rotation",
            ),
            (
                "1,1,1,0.5,-1 0 0 0 1 0 0 0 1,0 0 500,0.1".to_string(),
                1,
                "det R",
            ),
            (
                format!("{ok}\n2,1,1,0.5,{I},0 0 5,0.2\n1,1,2,0.5,{I},0 0 5,0.2"),
                3,
                "line 1",
            ),
        ];
        for (text, line, says) in cases {
            let (l, m) = parse_results(&text).unwrap_err();
            assert_eq!(l, line, "{m}");
            assert!(m.contains(says), "{m} should say {says}");
        }
    }
}
