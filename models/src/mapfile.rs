//! Parsers for map files: MovingAI `.map` and `.scen`, and ROS map_server PGM + YAML; and the
//! writer of a map_server map from what the robot's sonar has seen ([`map_files`]).
//!
//! They take text or bytes the caller has read; errors name the line (1-based), column, key or
//! value that was wrong, and quote what they found cut to a readable length (`text::excerpt`).

use thiserror::Error;

use crate::grid::{Grid, KnownMap, Placement};
use crate::occupancy::OccupancyGrid;
use crate::text::excerpt;

/// What was wrong with a map, scenario, YAML or PGM file.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MapError {
    /// A header line is missing or does not read as expected.
    #[error("line {line}: expected {expected}, found `{found}`")]
    Header {
        /// 1-based line number.
        line: usize,
        /// What the line should have been.
        expected: &'static str,
        /// What it was (empty at the end of the text).
        found: String,
    },
    /// A map row holds a character that is neither passable nor blocked.
    #[error("line {line}, column {column}: unknown map character {ch:?}")]
    BadChar {
        /// 1-based line number.
        line: usize,
        /// 1-based column (in characters).
        column: usize,
        /// The character.
        ch: char,
    },
    /// A map row is not as wide as the header says.
    #[error("line {line}: map row has {found} cells, expected {expected}")]
    RowLength {
        /// 1-based line number.
        line: usize,
        /// Width from the header.
        expected: usize,
        /// Cells in the row.
        found: usize,
    },
    /// A line that is not blank follows the rows the header declares.
    #[error("line {line}: more rows than the {height} the header declares")]
    ExtraRow {
        /// The first such line.
        line: usize,
        /// Height from the header.
        height: usize,
    },
    /// The map ends before all rows were read.
    #[error("line {line}: map ends after {found} rows, expected {expected}")]
    MissingRows {
        /// The line after the last one read.
        line: usize,
        /// Height from the header.
        expected: usize,
        /// Rows found.
        found: usize,
    },
    /// A scenario line does not have the 9 tab-separated fields.
    #[error("line {line}: scenario has {found} fields, expected 9")]
    ScenFields {
        /// 1-based line number.
        line: usize,
        /// Fields found.
        found: usize,
    },
    /// A field or key has a value that cannot be used.
    #[error("line {line}: bad value `{value}` for {key}: {reason}")]
    BadValue {
        /// 1-based line number.
        line: usize,
        /// Field or key name.
        key: &'static str,
        /// The value found.
        value: String,
        /// Why it is wrong.
        reason: &'static str,
    },
    /// A YAML line is not `key: value`.
    #[error("line {line}: expected `key: value`, found `{found}`")]
    YamlSyntax {
        /// 1-based line number.
        line: usize,
        /// The line.
        found: String,
    },
    /// A YAML key appears twice.
    #[error("line {line}: duplicate key {key}")]
    DuplicateKey {
        /// 1-based line number of the second occurrence.
        line: usize,
        /// The key.
        key: String,
    },
    /// A required YAML key is missing.
    #[error("missing key {key}")]
    MissingKey {
        /// The key.
        key: &'static str,
    },
    /// The PGM header is malformed.
    #[error("pgm line {line}: bad {field}: {found}")]
    PgmHeader {
        /// 1-based line number in the header.
        line: usize,
        /// Header field (`magic`, `width`, `height`, `maxval`).
        field: &'static str,
        /// What was found.
        found: String,
    },
    /// The PGM pixel data is short or holds a bad sample.
    #[error("pgm pixel data: {problem}")]
    PgmData {
        /// What is wrong, with sample index or line.
        problem: String,
    },
    /// A PNG map image cannot be read, or is too large.
    #[error("png image: {problem}")]
    Png {
        /// What is wrong.
        problem: String,
    },
}

/// A MovingAI `.map` into a known map with the given cell size and origin (0, 0).
///
/// Passable: `.` `G` `S`; blocked: `@` `O` `T` `W`. Row 0 of the file is the top row.
pub fn parse_movingai_map(text: &str, cell_size: f64) -> Result<KnownMap, MapError> {
    if !(cell_size > 0.0 && cell_size.is_finite()) {
        return Err(MapError::BadValue {
            line: 0,
            key: "cell size",
            value: cell_size.to_string(),
            reason: "expected a positive number",
        });
    }
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
    let mut next = |expected| {
        lines
            .next()
            .map(|(n, l)| (n, l.trim_end_matches('\r')))
            .ok_or(MapError::Header {
                line: text.lines().count() + 1,
                expected,
                found: String::new(),
            })
    };
    let (n, l) = next("`type octile`")?;
    // Words apart by any white space, as the format's own readers take them.
    if !l.split_whitespace().eq(["type", "octile"]) {
        return Err(header(n, "`type octile`", l));
    }
    let height = header_number(next("`height H`")?, "height", "`height H`")?;
    let width = header_number(next("`width W`")?, "width", "`width W`")?;
    let (n, l) = next("`map`")?;
    if l.trim() != "map" {
        return Err(header(n, "`map`", l));
    }
    let n_cells = width.checked_mul(height).ok_or(MapError::BadValue {
        line: n - 1,
        key: "width",
        value: width.to_string(),
        reason: "width × height is too large",
    })?;
    let mut blocked = Vec::with_capacity(n_cells.min(1 << 26));
    let mut rows = 0;
    let mut last_line = n;
    for (n, l) in lines.by_ref().take(height) {
        last_line = n;
        // White space after a row is no cell (an editor may leave it there).
        let l = l.trim_end();
        let mut cells = 0;
        for (c, ch) in l.chars().enumerate() {
            let b = match ch {
                '.' | 'G' | 'S' => false,
                '@' | 'O' | 'T' | 'W' => true,
                _ => {
                    return Err(MapError::BadChar {
                        line: n,
                        column: c + 1,
                        ch,
                    })
                }
            };
            blocked.push(b);
            cells += 1;
        }
        if cells != width {
            return Err(MapError::RowLength {
                line: n,
                expected: width,
                found: cells,
            });
        }
        rows += 1;
    }
    if rows != height {
        return Err(MapError::MissingRows {
            line: last_line + 1,
            expected: height,
            found: rows,
        });
    }
    // Blank lines may end the file; anything else is a row the header does not count.
    if let Some((line, _)) = lines.find(|(_, l)| !l.trim().is_empty()) {
        return Err(MapError::ExtraRow { line, height });
    }
    let blocked = Grid::from_vec(width, height, blocked).ok_or(MapError::MissingRows {
        line: last_line + 1,
        expected: height,
        found: rows,
    })?;
    Ok(KnownMap {
        blocked,
        placement: Placement {
            cell_size,
            origin_x: 0.0,
            origin_y: 0.0,
        },
    })
}

fn header(line: usize, expected: &'static str, found: &str) -> MapError {
    MapError::Header {
        line,
        expected,
        found: excerpt(found),
    }
}

fn header_number(
    (line, l): (usize, &str),
    key: &'static str,
    expected: &'static str,
) -> Result<usize, MapError> {
    let mut parts = l.split_whitespace();
    if parts.next() != Some(key) {
        return Err(header(line, expected, l));
    }
    let value = parts.next().unwrap_or("");
    match (value.parse::<usize>(), parts.next()) {
        (Ok(v), None) if v > 0 => Ok(v),
        _ => Err(MapError::BadValue {
            line,
            key,
            value: excerpt(value),
            reason: "expected a positive integer",
        }),
    }
}

/// One query of a MovingAI `.scen` file; x is the column and y the row from the top.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioRow {
    /// 1-based line number in the file.
    pub line: usize,
    /// Difficulty bucket.
    pub bucket: u32,
    /// Map file name as written.
    pub map: String,
    /// Map width.
    pub map_width: usize,
    /// Map height.
    pub map_height: usize,
    /// Start column.
    pub start_x: usize,
    /// Start row.
    pub start_y: usize,
    /// Goal column.
    pub goal_x: usize,
    /// Goal row.
    pub goal_y: usize,
    /// Optimal octile length.
    pub optimal_length: f64,
    /// Decimals the file prints the length with.
    pub length_decimals: u32,
}

impl ScenarioRow {
    /// Whether a computed length matches the expected one: within 1e-6 relative, or within half
    /// a unit of the last decimal the file prints, whichever is wider (some files print 3.41421
    /// for 2 + √2, which is 1.04e-6 relative off). A length printed without decimals is a whole
    /// number of straight moves, exact: 1e-6 relative alone (half a unit would let 6.41421 pass
    /// for 6).
    pub fn matches(&self, length: f64) -> bool {
        let printed = if self.length_decimals == 0 {
            0.0
        } else {
            0.5 * 10f64.powi(-(self.length_decimals as i32)) * (1.0 + 1e-9)
        };
        let tolerance = (1e-6 * self.optimal_length.abs()).max(printed);
        (length - self.optimal_length).abs() <= tolerance
    }
}

/// A MovingAI `.scen` file (`version 1`, then 9 tab-separated fields per line).
///
/// Blank lines are skipped. Cell coordinates are checked against the map size on the line.
pub fn parse_scen(text: &str) -> Result<Vec<ScenarioRow>, MapError> {
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
    match lines.next() {
        Some((_, l)) if l.trim() == "version 1" || l.trim() == "version 1.0" => {}
        Some((n, l)) => return Err(header(n, "`version 1`", l)),
        None => return Err(header(1, "`version 1`", "")),
    }
    let mut rows = Vec::new();
    for (n, l) in lines {
        let l = l.trim_end_matches('\r');
        if l.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = l.split('\t').collect();
        if f.len() != 9 {
            return Err(MapError::ScenFields {
                line: n,
                found: f.len(),
            });
        }
        let int = |i: usize, key: &'static str| {
            f[i].trim()
                .parse::<usize>()
                .map_err(|_| MapError::BadValue {
                    line: n,
                    key,
                    value: excerpt(f[i]),
                    reason: "expected a non-negative integer",
                })
        };
        let bucket = int(0, "bucket")?;
        let map_width = int(2, "map width")?;
        let map_height = int(3, "map height")?;
        let start_x = int(4, "start_x")?;
        let start_y = int(5, "start_y")?;
        let goal_x = int(6, "goal_x")?;
        let goal_y = int(7, "goal_y")?;
        for (v, key, limit) in [
            (start_x, "start_x", map_width),
            (goal_x, "goal_x", map_width),
            (start_y, "start_y", map_height),
            (goal_y, "goal_y", map_height),
        ] {
            if v >= limit {
                return Err(MapError::BadValue {
                    line: n,
                    key,
                    value: v.to_string(),
                    reason: "outside the map size the row gives (its fields 3 and 4)",
                });
            }
        }
        let optimal_length = match f[8].trim().parse::<f64>() {
            Ok(v) if v >= 0.0 && v.is_finite() => v,
            _ => {
                return Err(MapError::BadValue {
                    line: n,
                    key: "optimal_length",
                    value: excerpt(f[8]),
                    reason: "expected a non-negative number",
                })
            }
        };
        rows.push(ScenarioRow {
            line: n,
            bucket: u32::try_from(bucket).map_err(|_| MapError::BadValue {
                line: n,
                key: "bucket",
                value: excerpt(f[0]),
                reason: "too large",
            })?,
            map: f[1].to_string(),
            map_width,
            map_height,
            start_x,
            start_y,
            goal_x,
            goal_y,
            optimal_length,
            length_decimals: f[8]
                .trim()
                .split_once('.')
                .map_or(0, |(_, frac)| frac.len() as u32),
        });
    }
    Ok(rows)
}

/// How map_server turns pixel values into occupancy (`mode` in the YAML).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MapMode {
    /// Occupied, free or unknown by the thresholds (the default).
    #[default]
    Trinary,
    /// Like trinary for occupied cells; in between is a scaled cost (not kept here).
    Scale,
    /// Pixel values are occupancy percentages (0–100).
    Raw,
}

/// The map_server YAML that goes with a PGM.
#[derive(Debug, Clone, PartialEq)]
pub struct MapYaml {
    /// Image file name, relative to the YAML file.
    pub image: String,
    /// Cell size in metres.
    pub resolution: f64,
    /// World pose of the lower-left pixel: x, y, yaw (yaw is kept but not applied).
    pub origin: [f64; 3],
    /// When true, white means occupied.
    pub negate: bool,
    /// Occupancy above which a cell is blocked.
    pub occupied_thresh: f64,
    /// Occupancy below which a cell is free.
    pub free_thresh: f64,
    /// Interpretation of the pixel values.
    pub mode: MapMode,
}

/// A map_server YAML: `key: value` lines, `#` comments; unknown keys are ignored.
///
/// Required keys: `image`, `resolution`, `origin`, `negate`, `occupied_thresh`, `free_thresh`;
/// `mode` is optional (`trinary`, `scale` or `raw`).
pub fn parse_map_yaml(text: &str) -> Result<MapYaml, MapError> {
    let mut image = None;
    let mut resolution = None;
    let mut origin = None;
    let mut negate = None;
    let mut occupied = None;
    let mut free = None;
    let mut free_at = (0, String::new());
    let mut mode = None;
    let mut seen: Vec<String> = Vec::new();
    // The document's `key: value` lines with their line numbers: its own lines, or the entries
    // of a flow mapping (`{image: a.pgm, resolution: 0.05, …}`), each at the line it begins on.
    let entries = match flow_entries(text)? {
        Some(e) => e,
        None => text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.to_string()))
            .collect(),
    };
    let mut lines = entries.iter().map(|(n, l)| (*n, l.as_str())).peekable();
    while let Some((line, raw)) = lines.next() {
        let l = strip_comment(raw).trim();
        if l.is_empty() || l == "---" {
            continue;
        }
        let Some((key, value)) = l.split_once(':') else {
            return Err(MapError::YamlSyntax {
                line,
                found: excerpt(raw),
            });
        };
        let (key, value) = (key.trim(), value.trim());
        if key.is_empty() {
            return Err(MapError::YamlSyntax {
                line,
                found: excerpt(raw),
            });
        }
        if seen.iter().any(|k| k == key) {
            return Err(MapError::DuplicateKey {
                line,
                key: excerpt(key),
            });
        }
        seen.push(key.to_string());
        let bad = |key: &'static str, reason: &'static str| MapError::BadValue {
            line,
            key,
            value: excerpt(value),
            reason,
        };
        match key {
            "image" => {
                let v = unquote(value);
                if v.is_empty() {
                    return Err(bad("image", "expected a file name"));
                }
                image = Some(v.to_string());
            }
            "resolution" => {
                resolution = Some(
                    number(value)
                        .filter(|&v| v > 0.0)
                        .ok_or(bad("resolution", "expected a positive number"))?,
                )
            }
            "origin" => {
                let (items, shown) = if value.is_empty() {
                    // A block sequence, as a YAML writer may lay it out: a `- v` line each,
                    // shown in an error as the flow sequence it stands for.
                    let mut items = Vec::new();
                    while let Some(item) = lines.peek().and_then(|(_, r)| block_item(r)) {
                        items.push(item);
                        lines.next();
                    }
                    let shown = format!("[{}]", items.join(", "));
                    (items, shown)
                } else {
                    let inner = value
                        .strip_prefix('[')
                        .and_then(|v| v.strip_suffix(']'))
                        .ok_or(bad("origin", "expected [x, y, yaw]"))?;
                    (inner.split(',').collect(), value.to_string())
                };
                let parts: Option<Vec<f64>> = items.into_iter().map(number).collect();
                match parts.as_deref() {
                    Some(&[x, y, yaw]) => origin = Some([x, y, yaw]),
                    _ => {
                        return Err(MapError::BadValue {
                            line,
                            key: "origin",
                            value: excerpt(&shown),
                            reason: "expected [x, y, yaw]",
                        })
                    }
                }
            }
            "negate" => {
                negate = Some(match value {
                    "0" | "false" | "False" => false,
                    "1" | "true" | "True" => true,
                    _ => return Err(bad("negate", "expected 0 or 1")),
                })
            }
            "occupied_thresh" => {
                occupied = Some(
                    number(value)
                        .filter(|v| (0.0..=1.0).contains(v))
                        .ok_or(bad("occupied_thresh", "expected a number in [0, 1]"))?,
                )
            }
            "free_thresh" => {
                free = Some(
                    number(value)
                        .filter(|v| (0.0..=1.0).contains(v))
                        .ok_or(bad("free_thresh", "expected a number in [0, 1]"))?,
                );
                free_at = (line, excerpt(value));
            }
            "mode" => {
                mode = Some(match unquote(value) {
                    "trinary" => MapMode::Trinary,
                    "scale" => MapMode::Scale,
                    "raw" => MapMode::Raw,
                    _ => return Err(bad("mode", "expected trinary, scale or raw")),
                })
            }
            _ => {}
        }
    }
    // A cell can be free or occupied, not both.
    if let (Some(f), Some(o)) = (free, occupied) {
        if f >= o {
            return Err(MapError::BadValue {
                line: free_at.0,
                key: "free_thresh",
                value: free_at.1,
                reason: "must be below occupied_thresh",
            });
        }
    }
    Ok(MapYaml {
        image: image.ok_or(MapError::MissingKey { key: "image" })?,
        resolution: resolution.ok_or(MapError::MissingKey { key: "resolution" })?,
        origin: origin.ok_or(MapError::MissingKey { key: "origin" })?,
        negate: negate.ok_or(MapError::MissingKey { key: "negate" })?,
        occupied_thresh: occupied.ok_or(MapError::MissingKey {
            key: "occupied_thresh",
        })?,
        free_thresh: free.ok_or(MapError::MissingKey { key: "free_thresh" })?,
        mode: mode.unwrap_or_default(),
    })
}

/// The entries of a YAML document that is one flow mapping (`{key: value, …}`, on one line or
/// several), as `key: value` texts with the line each begins on; `None` for a block document.
/// Commas inside `[…]` or quotes belong to their value.
fn flow_entries(text: &str) -> Result<Option<Vec<(usize, String)>>, MapError> {
    let mut content = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, strip_comment(l).trim()))
        .filter(|(_, l)| !l.is_empty() && *l != "---");
    let Some((first, l)) = content.next() else {
        return Ok(None);
    };
    if !l.starts_with('{') {
        return Ok(None);
    }
    let mut entries = Vec::new();
    let mut cur = String::new();
    let (mut cur_line, mut depth, mut quote) = (first, 0usize, None);
    let mut closed = false;
    // The line as the file has it, for an error.
    let syntax = |line: usize| MapError::YamlSyntax {
        line,
        found: excerpt(strip_comment(text.lines().nth(line - 1).unwrap_or("")).trim()),
    };
    for (line, l) in std::iter::once((first, &l[1..])).chain(content) {
        if closed {
            return Err(syntax(line));
        }
        if cur.trim().is_empty() {
            cur_line = line;
        }
        for ch in l.chars() {
            // Nothing may follow the mapping's closing brace.
            if closed {
                return Err(syntax(line));
            }
            match (ch, quote) {
                ('"' | '\'', None) => quote = Some(ch),
                (c, Some(q)) if c == q => quote = None,
                (_, Some(_)) => {}
                ('[' | '{', None) => depth += 1,
                (']', None) => depth = depth.saturating_sub(1),
                ('}', None) if depth == 0 => {
                    closed = true;
                    continue;
                }
                ('}', None) => depth -= 1,
                (',', None) if depth == 0 => {
                    if !cur.trim().is_empty() {
                        entries.push((cur_line, cur.trim().to_string()));
                    }
                    cur.clear();
                    continue;
                }
                _ => {}
            }
            if cur.trim().is_empty() {
                cur_line = line;
            }
            cur.push(ch);
        }
        cur.push(' ');
    }
    if !closed {
        return Err(syntax(first));
    }
    if !cur.trim().is_empty() {
        entries.push((cur_line, cur.trim().to_string()));
    }
    Ok(Some(entries))
}

/// The value of a block sequence's item line (`- v`, indented or not), if `raw` is one.
fn block_item(raw: &str) -> Option<&str> {
    let rest = strip_comment(raw).trim().strip_prefix('-')?;
    (rest.is_empty() || rest.starts_with([' ', '\t'])).then(|| rest.trim())
}

fn strip_comment(l: &str) -> &str {
    // A `#` starts a comment unless it is inside quotes; map files rarely quote one.
    let mut in_quote = None;
    for (i, ch) in l.char_indices() {
        match (ch, in_quote) {
            ('"' | '\'', None) => in_quote = Some(ch),
            (c, Some(q)) if c == q => in_quote = None,
            ('#', None) => return &l[..i],
            _ => {}
        }
    }
    l
}

fn unquote(v: &str) -> &str {
    let v = v.trim();
    for q in ['"', '\''] {
        if let Some(inner) = v.strip_prefix(q).and_then(|s| s.strip_suffix(q)) {
            return inner;
        }
    }
    v
}

fn number(v: &str) -> Option<f64> {
    v.trim().parse::<f64>().ok().filter(|x| x.is_finite())
}

/// A grayscale PGM image: `P5` (binary) or `P2` (ASCII), maxval up to 65535.
#[derive(Debug, Clone, PartialEq)]
pub struct Pgm {
    /// Pixel values, row-major, row 0 at the top.
    pub pixels: Grid<u16>,
    /// The largest value a pixel may take.
    pub maxval: u16,
}

/// Parses a PGM image (P5 or P2; 16-bit P5 samples are big-endian, as the format says).
pub fn parse_pgm(bytes: &[u8]) -> Result<Pgm, MapError> {
    let mut cur = PgmCursor {
        bytes,
        pos: 0,
        line: 1,
    };
    let magic = cur.token();
    let binary = match magic {
        Some(b"P5") => true,
        Some(b"P2") => false,
        other => {
            return Err(MapError::PgmHeader {
                line: 1,
                field: "magic",
                found: other
                    .map(|t| excerpt(&String::from_utf8_lossy(t)))
                    .unwrap_or_default(),
            })
        }
    };
    let width = cur.header_number("width", u32::MAX as u64)? as usize;
    let height = cur.header_number("height", u32::MAX as u64)? as usize;
    let maxval = cur.header_number("maxval", 65535)? as u16;
    let sample = if maxval > 255 { 2 } else { 1 };
    // At most 2³² pixels, whose bytes fit in memory (on a 32-bit board too).
    let n = width
        .checked_mul(height)
        .filter(|&n| n as u64 <= 1 << 32 && n.checked_mul(sample).is_some())
        .ok_or(MapError::PgmHeader {
            line: cur.line,
            field: "height",
            found: format!("{width}×{height} is too large"),
        })?;
    let mut data = Vec::with_capacity(n.min(bytes.len()));
    if binary {
        // Exactly one whitespace byte separates the header from the samples; but a header
        // written with CR LF line ends (by a program on Windows) ends in two, which the samples'
        // count then tells: read as one, the image would be shifted by a pixel.
        let crlf = bytes.get(cur.pos..cur.pos + 2) == Some(b"\r\n");
        cur.pos += 1;
        if crlf && bytes.len() - cur.pos == n * sample + 1 {
            cur.pos += 1;
        } else if crlf && bytes.len() - cur.pos > n * sample + 1 {
            return Err(MapError::PgmData {
                problem: format!(
                    "the header ends in CR LF, and {} bytes follow it for the {} of \
                     {width}×{height} pixels, so where they start is unclear (a file converted \
                     to Windows line ends has its binary pixels changed too)",
                    bytes.len() - cur.pos - 1,
                    n * sample
                ),
            });
        }
        let body = bytes.get(cur.pos..).unwrap_or(&[]);
        if body.len() < n * sample {
            return Err(MapError::PgmData {
                problem: format!(
                    "expected {} bytes for {width}×{height} pixels, found {}",
                    n * sample,
                    body.len()
                ),
            });
        }
        if sample == 1 {
            data.extend(body[..n].iter().map(|&b| b as u16));
        } else {
            data.extend(
                body[..2 * n]
                    .chunks_exact(2)
                    .map(|c| u16::from_be_bytes([c[0], c[1]])),
            );
        }
        if let Some(i) = data.iter().position(|&v| v > maxval) {
            return Err(MapError::PgmData {
                problem: format!(
                    "pixel {i} (row {}, column {}) is {}, above maxval {maxval}",
                    i / width,
                    i % width,
                    data[i]
                ),
            });
        }
    } else {
        for i in 0..n {
            let tok = cur.token().ok_or(MapError::PgmData {
                problem: format!("expected {n} samples, found {i}"),
            })?;
            // The cursor stops right after the token, so this is the token's line.
            let line = cur.line;
            let v = std::str::from_utf8(tok)
                .ok()
                .and_then(|t| t.parse::<u16>().ok())
                .filter(|&v| v <= maxval)
                .ok_or_else(|| MapError::PgmData {
                    problem: format!(
                        "line {line}: sample {i} is `{}`, expected an integer ≤ {maxval}",
                        String::from_utf8_lossy(tok)
                    ),
                })?;
            data.push(v);
        }
    }
    let pixels = Grid::from_vec(width, height, data).ok_or(MapError::PgmData {
        problem: "pixel count does not match the size".to_string(),
    })?;
    Ok(Pgm { pixels, maxval })
}

struct PgmCursor<'a> {
    bytes: &'a [u8],
    pos: usize,
    line: usize,
}

impl<'a> PgmCursor<'a> {
    /// The next whitespace-separated token, skipping `#` comments.
    fn token(&mut self) -> Option<&'a [u8]> {
        loop {
            match self.bytes.get(self.pos)? {
                b'\n' => {
                    self.line += 1;
                    self.pos += 1;
                }
                b' ' | b'\t' | b'\r' | 0x0b | 0x0c => self.pos += 1,
                b'#' => {
                    while self.bytes.get(self.pos).is_some_and(|&b| b != b'\n') {
                        self.pos += 1;
                    }
                }
                _ => break,
            }
        }
        let start = self.pos;
        while self
            .bytes
            .get(self.pos)
            .is_some_and(|b| !b.is_ascii_whitespace() && *b != b'#')
        {
            self.pos += 1;
        }
        Some(&self.bytes[start..self.pos])
    }

    fn header_number(&mut self, field: &'static str, max: u64) -> Result<u64, MapError> {
        let tok = self.token();
        let line = self.line;
        tok.and_then(|t| std::str::from_utf8(t).ok())
            .and_then(|t| t.parse::<u64>().ok())
            .filter(|&v| v > 0 && v <= max)
            .ok_or_else(|| MapError::PgmHeader {
                line,
                field,
                found: tok
                    .map(|t| format!("`{}`", excerpt(&String::from_utf8_lossy(t))))
                    .unwrap_or_else(|| "end of file".to_string()),
            })
    }
}

/// The first bytes of every PNG file.
pub const PNG_SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";

/// The most pixels a PNG map image may hold: 8192 × 8192, far above any map (a PNG compresses
/// a map so well that the file's size bounds its pixels poorly).
pub const MAX_PNG_PIXELS: u64 = 1 << 26;

/// A known map from a map image and its YAML: a PNG when the bytes start as one (with the `png`
/// feature), a PGM otherwise.
pub fn known_map_from_image(bytes: &[u8], yaml: &MapYaml) -> Result<KnownMap, MapError> {
    if bytes.starts_with(PNG_SIGNATURE) {
        known_map_from_png(bytes, yaml)
    } else {
        known_map_from_pgm(bytes, yaml)
    }
}

#[cfg(not(feature = "png"))]
fn known_map_from_png(_: &[u8], _: &MapYaml) -> Result<KnownMap, MapError> {
    Err(MapError::Png {
        problem: "this build reads PGM map images only".to_string(),
    })
}

/// A known map from a PNG map image (grey or colour, 8 or 16 bits, with or without alpha) and
/// its YAML. As for a PGM, a pixel's shade is its grey level; a colour pixel's is the mean of
/// its red, green and blue, as map_server takes it. Alpha is left out, except in `scale` mode,
/// where a pixel that is not opaque is unknown (free), as map_server reads it.
#[cfg(feature = "png")]
fn known_map_from_png(bytes: &[u8], yaml: &MapYaml) -> Result<KnownMap, MapError> {
    use image::{DynamicImage as D, ImageFormat};
    let unreadable = |e: image::ImageError| MapError::Png {
        problem: format!("not a readable PNG image: {e}"),
    };
    let reader = image::io::Reader::with_format(std::io::Cursor::new(bytes), ImageFormat::Png);
    let (w, h) = reader.into_dimensions().map_err(unreadable)?;
    if u64::from(w) * u64::from(h) > MAX_PNG_PIXELS {
        return Err(MapError::Png {
            problem: format!(
                "{w} × {h} pixels is above the {MAX_PNG_PIXELS} pixels a map may have"
            ),
        });
    }
    let img = image::load_from_memory_with_format(bytes, ImageFormat::Png).map_err(unreadable)?;
    let (w, h) = (w as usize, h as usize);
    let scale = yaml.mode == MapMode::Scale;
    // The mean of the first `colours` of every `channels` samples (NaN, unknown, for a pixel
    // whose alpha, the sample after its colours, is below `opaque` in scale mode).
    fn shades<T: Copy + Into<f64>>(
        raw: &[T],
        channels: usize,
        colours: usize,
        scale: bool,
        opaque: f64,
    ) -> impl Iterator<Item = f64> + '_ {
        raw.chunks_exact(channels).map(move |px| {
            if scale && channels > colours && px[colours].into() < opaque {
                return f64::NAN;
            }
            let sum: f64 = px[..colours].iter().map(|&v| v.into()).sum();
            sum / colours as f64
        })
    }
    use image::ColorType as C;
    let (channels, colours) = match img.color() {
        C::L8 | C::L16 => (1, 1),
        C::La8 | C::La16 => (2, 1),
        C::Rgb8 | C::Rgb16 => (3, 3),
        C::Rgba8 | C::Rgba16 => (4, 3),
        other => {
            return Err(MapError::Png {
                problem: format!("colour type {other:?} is not a map image's"),
            })
        }
    };
    let wide: Option<&[u16]> = match &img {
        D::ImageLuma16(b) => Some(b.as_raw()),
        D::ImageLumaA16(b) => Some(b.as_raw()),
        D::ImageRgb16(b) => Some(b.as_raw()),
        D::ImageRgba16(b) => Some(b.as_raw()),
        _ => None,
    };
    match wide {
        Some(raw) => {
            let max = 65535.0;
            known_map_from_shades(w, h, shades(raw, channels, colours, scale, max), max, yaml)
        }
        // The 8-bit images' samples, one byte each.
        None => {
            let (raw, max) = (img.as_bytes(), 255.0);
            known_map_from_shades(w, h, shades(raw, channels, colours, scale, max), max, yaml)
        }
    }
}

/// A known map from a map_server PGM and its YAML: blocked where occupancy > `occupied_thresh`
/// (see [`known_map_from_shades`]).
pub fn known_map_from_pgm(bytes: &[u8], yaml: &MapYaml) -> Result<KnownMap, MapError> {
    let pgm = parse_pgm(bytes)?;
    let (w, h) = (pgm.pixels.width(), pgm.pixels.height());
    let shades = pgm.pixels.data().iter().map(|&v| f64::from(v));
    known_map_from_shades(w, h, shades, f64::from(pgm.maxval), yaml)
}

/// A known map from the shades of a `width` × `height` map image (row-major, row 0 at the
/// top; for a colour image, the mean of its colour channels, alpha left out) with samples up to
/// `maxval`, and its YAML: blocked where occupancy > `occupied_thresh`.
///
/// Occupancy p = (maxval − v) / maxval, or v / maxval with `negate` (for 8-bit images this is
/// map_server's (255 − v) / 255). In `raw` mode the pixel is the occupancy in percent, as
/// map_server reads it: r = round(255 · v / maxval) (the sample itself in an 8-bit image),
/// p = r / 100, and r above 100 is unknown (255 is how such maps mark it), which counts as free
/// like the unknown shades of the other modes. A NaN shade is unknown too. The placement's
/// origin is the YAML origin (the lower-left corner); its yaw is not applied.
pub fn known_map_from_shades(
    width: usize,
    height: usize,
    shades: impl Iterator<Item = f64>,
    maxval: f64,
    yaml: &MapYaml,
) -> Result<KnownMap, MapError> {
    let blocked: Vec<bool> = shades
        .map(|v| {
            let p = match (yaml.mode, yaml.negate) {
                (MapMode::Raw, _) => {
                    let percent = (255.0 * v / maxval).round();
                    if percent > 100.0 {
                        return false;
                    }
                    percent / 100.0
                }
                (_, false) => (maxval - v) / maxval,
                (_, true) => v / maxval,
            };
            p > yaml.occupied_thresh
        })
        .collect();
    Ok(KnownMap {
        blocked: Grid::from_vec(width, height, blocked).ok_or(MapError::PgmData {
            problem: "pixel count does not match the size".to_string(),
        })?,
        placement: Placement {
            cell_size: yaml.resolution,
            origin_x: yaml.origin[0],
            origin_y: yaml.origin[1],
        },
    })
}

/// A map_server map (an image and its YAML) of what an occupancy grid has seen.
#[derive(Debug, Clone, PartialEq)]
pub struct MapFiles {
    /// The image: a binary 8-bit PGM (`P5`), row 0 at the top, one pixel a cell.
    pub pgm: Vec<u8>,
    /// The YAML that goes with it, naming the image as [`map_files`] was given it.
    pub yaml: String,
    /// The image's size in cells: width, height.
    pub size: (usize, usize),
}

/// The pixel of an obstacle cell in a written map (black).
pub const MAP_OCCUPIED: u8 = 0;
/// The pixel of a free cell in a written map (white, as map_server's map saver writes it).
pub const MAP_FREE: u8 = 254;
/// The pixel of an unknown cell in a written map (grey, as map_server's map saver writes it).
pub const MAP_UNKNOWN: u8 = 205;

/// The occupancy that a written map's YAML says a cell is occupied above.
pub const MAP_OCCUPIED_THRESH: f64 = 0.65;
/// The occupancy that a written map's YAML says a cell is free below: map_server's map
/// saver's, under the grey's (255 − 205) / 255 = 0.19608, so grey reads as unknown.
pub const MAP_FREE_THRESH: f64 = 0.196;

/// Whether a written map's YAML can name its image `image`: not empty, no quote mark `'` (the
/// YAML holds the name in single quotes) and no control character; the error says which.
pub fn check_image_name(image: &str) -> Result<(), String> {
    if image.is_empty() {
        return Err("the map's image has no name".to_string());
    }
    match image.chars().find(|&c| c == '\'' || c.is_control()) {
        Some(c) => Err(format!(
            "the map's image name {image:?} holds {c:?}, which its YAML cannot hold: name it otherwise"
        )),
        None => Ok(()),
    }
}

/// The map that `grid` has learnt, as map_server files: the YAML names the image `image` (a
/// file name beside the YAML).
///
/// The image covers the cells any reading has changed ([`OccupancyGrid::bounds`]), a pixel
/// each, the top row the northernmost: an obstacle (log-odds above the grid's
/// `occupied_threshold`, as the navigator sees it) is [`MAP_OCCUPIED`]; a cell seen through more
/// than seen occupied (log-odds below 0) is [`MAP_FREE`]; any other cell (never seen, or with
/// evidence short of an obstacle) is [`MAP_UNKNOWN`]. The YAML says `mode: trinary`, the cell
/// size as the resolution, the lower-left cell's corner as the origin (yaw 0), `negate: 0` and
/// the thresholds [`MAP_OCCUPIED_THRESH`] and [`MAP_FREE_THRESH`]. Read back by
/// [`parse_map_yaml`] and [`known_map_from_pgm`] (or by map_server), its blocked cells are the
/// grid's obstacles, in the same places.
///
/// `Ok(None)` when no reading has changed the grid (nothing to draw). An image name that the
/// YAML could not hold ([`check_image_name`]) is an error that says so.
pub fn map_files(grid: &OccupancyGrid, image: &str) -> Result<Option<MapFiles>, String> {
    check_image_name(image)?;
    let Some(b) = grid.bounds() else {
        return Ok(None);
    };
    let (w, h) = (
        (b.ix_max - b.ix_min + 1) as usize,
        (b.iy_max - b.iy_min + 1) as usize,
    );
    let mut pgm = format!("P5\n{w} {h}\n255\n").into_bytes();
    pgm.reserve(w * h);
    for iy in (b.iy_min..=b.iy_max).rev() {
        for ix in b.ix_min..=b.ix_max {
            pgm.push(if grid.is_obstacle(ix, iy) {
                MAP_OCCUPIED
            } else if grid.log_odds(ix, iy) < 0.0 {
                MAP_FREE
            } else {
                MAP_UNKNOWN
            });
        }
    }
    let s = grid.params().cell_size;
    // Shortest round-trip decimals: read back, the numbers are these doubles.
    let yaml = format!(
        "image: '{image}'\nmode: trinary\nresolution: {s}\norigin: [{}, {}, 0]\nnegate: 0\noccupied_thresh: {MAP_OCCUPIED_THRESH}\nfree_thresh: {MAP_FREE_THRESH}\n",
        b.ix_min as f64 * s,
        b.iy_min as f64 * s,
    );
    Ok(Some(MapFiles {
        pgm,
        yaml,
        size: (w, h),
    }))
}
