//! A small Mamdani fuzzy engine and the paper's two 25-rule controllers (heading and speed).
//!
//! # Engine
//! A controller has two inputs, φ (the direction of minimum potential relative to the robot
//! axis) and the controller's own previous output, and one output. Each variable has a universe
//! [min, max] and named terms, triangular `tri = [a, b, c]` or trapezoidal
//! `trap = [a, b, c, d]` (a ≤ b ≤ c ≤ d; a == b or c == d give shoulders). The rule table has a
//! row per term of the previous output and a column per φ term; the cell names the output term.
//!
//! Inference is Mamdani: a rule fires with the MIN of its two input degrees, clips its output
//! term at that level, rules are aggregated with MAX, and the crisp output is the centroid of the
//! aggregate sampled at `resolution` evenly spaced points of the output universe. Inputs are
//! clamped to their universes first; a NaN input is taken as its universe's midpoint.
//! When no rule fires (possible only when the terms leave gaps in a universe), the output is the
//! previous output clamped to the output universe: the controller holds what it was doing.
//!
//! [`FuzzyConfig`] is data (read from the TOML configuration); [`FuzzyController`] is compiled
//! from it once, with term names resolved to indices and the output terms pre-sampled, so that
//! [`FuzzyController::evaluate`] does no string handling and no allocation.
//!
//! # The default controllers
//! Both use five evenly spaced triangular terms per variable (a Ruspini partition: at every point
//! the degrees sum to 1, and at a term's peak only that term is non-zero), with shoulders at the
//! ends of each universe, and the rule tables of the paper (NOTES.md, Tables I and II).
//! - heading: φ ∈ [−π/2, π/2] rad and previous Δω ∈ [−Δmax, Δmax] m/s, terms NB NM Z PM PB, give
//!   Δω ∈ [−Δmax, Δmax] (NB … PB). All terms are symmetric about 0 and Table I is
//!   point-symmetric, so f(−φ, −p) = −f(φ, p).
//! - speed: φ as above and previous speed ∈ [0, vmax] m/s, terms Z S M B VB, give the average
//!   speed ∈ [0, vmax] (Z … VB). Table II is symmetric in φ, so f(−φ, p) = f(φ, p). With the
//!   previous speed Z and φ Z it gives S, so a robot at rest starts moving.
//!
//! Sign convention: φ > 0 means the minimum lies to the left, Δω > 0 turns left.
//! Centroid defuzzification never reaches the universe ends: the extreme outputs are the
//! centroids of the end terms, 5/6 of the way from the midpoint to the end.

use crate::text::Num;
use serde::{Deserialize, Serialize};

/// Most terms a variable may have (keeps evaluation on the stack).
pub const MAX_TERMS: usize = 9;
/// Fewest and most sample points of the output universe.
pub const RESOLUTION_RANGE: (usize, usize) = (3, 100_001);
/// Default half-width Δmax of the heading controller's Δω universe, m/s.
pub const DEFAULT_DELTA_MAX: f64 = 0.25;
/// Default top vmax of the speed controller's universe, m/s.
pub const DEFAULT_V_MAX: f64 = 0.5;

/// A fuzzy configuration that cannot be compiled: what is wrong and where.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FuzzyError {
    /// The universe of a variable is empty or not finite.
    #[error(
        "variable {variable}: universe [{}, {}] is invalid, min must be below max and both finite",
        Num(*.min),
        Num(*.max)
    )]
    Universe {
        /// `phi`, `prev` or `output`.
        variable: &'static str,
        /// Lower end.
        min: f64,
        /// Upper end.
        max: f64,
    },
    /// A variable has no terms, or more than [`MAX_TERMS`].
    #[error("variable {variable}: {n} terms, between 1 and {max} allowed")]
    TermCount {
        /// `phi`, `prev` or `output`.
        variable: &'static str,
        /// Number of terms given.
        n: usize,
        /// The limit.
        max: usize,
    },
    /// Two terms of a variable share a name, or a name is empty.
    #[error("variable {variable}: term name \"{name}\" is empty or used twice")]
    TermName {
        /// `phi`, `prev` or `output`.
        variable: &'static str,
        /// The name.
        name: String,
    },
    /// A term's shape is malformed.
    #[error("variable {variable}, term \"{term}\": {reason}")]
    Shape {
        /// `phi`, `prev` or `output`.
        variable: &'static str,
        /// The term's name.
        term: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// The rule table does not have one row per term of `prev`.
    #[error("rules: {found} rows, expected one per prev term ({expected})")]
    RuleRows {
        /// Number of prev terms.
        expected: usize,
        /// Number of rows given.
        found: usize,
    },
    /// A rule row names a prev term that does not exist, or one already used.
    #[error("rules: row prev = \"{name}\" is not a prev term or is given twice")]
    RowLabel {
        /// The row's label.
        name: String,
    },
    /// A rule row does not have one entry per φ term.
    #[error(
        "rules: row prev = \"{prev}\" has {found} entries, expected one per phi term ({expected})"
    )]
    RowLength {
        /// The row's label.
        prev: String,
        /// Number of phi terms.
        expected: usize,
        /// Number of entries given.
        found: usize,
    },
    /// A rule names an output term that does not exist.
    #[error(
        "rules: row prev = \"{prev}\", column phi = \"{phi}\": unknown output term \"{name}\""
    )]
    UnknownOutputTerm {
        /// The row's label.
        prev: String,
        /// The φ term of the column.
        phi: String,
        /// The unknown name.
        name: String,
    },
    /// The resolution is out of range.
    #[error("resolution = {value}: must be between {min} and {max}")]
    Resolution {
        /// The value given.
        value: usize,
        /// Smallest allowed.
        min: usize,
        /// Largest allowed.
        max: usize,
    },
}

/// A named term: exactly one of `tri` or `trap`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TermConfig {
    /// The term's name, used by the rule table.
    pub name: String,
    /// Triangle [a, b, c]: 0 at a, 1 at b, 0 at c (a == b or b == c for a shoulder).
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        with = "crate::config::exact_len::option"
    )]
    pub tri: Option<[f64; 3]>,
    /// Trapezoid [a, b, c, d]: 0 at a, 1 from b to c, 0 at d.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        with = "crate::config::exact_len::option"
    )]
    pub trap: Option<[f64; 4]>,
}

impl TermConfig {
    /// A triangular term.
    pub fn tri(name: &str, a: f64, b: f64, c: f64) -> Self {
        TermConfig {
            name: name.to_owned(),
            tri: Some([a, b, c]),
            trap: None,
        }
    }

    /// A trapezoidal term.
    pub fn trap(name: &str, a: f64, b: f64, c: f64, d: f64) -> Self {
        TermConfig {
            name: name.to_owned(),
            tri: None,
            trap: Some([a, b, c, d]),
        }
    }
}

/// A linguistic variable: its universe and its terms, in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariableConfig {
    /// Lower end of the universe (rad for φ, m/s for speeds).
    pub min: f64,
    /// Upper end of the universe.
    pub max: f64,
    /// The terms.
    pub terms: Vec<TermConfig>,
}

impl VariableConfig {
    /// Five evenly spaced triangular terms over [min, max], peaks at min, ¼, ½, ¾ and max, the end
    /// terms being shoulders. Built from the midpoint so a universe symmetric about 0 gives terms
    /// that are exact mirror images.
    pub fn five_even(min: f64, max: f64, names: [&str; 5]) -> Self {
        let mid = 0.5 * (min + max);
        let half = 0.5 * (max - min);
        let p = |i: usize| mid + half * ((i as f64 - 2.0) / 2.0);
        let terms = (0..5)
            .map(|i| TermConfig::tri(names[i], p(i.saturating_sub(1)), p(i), p((i + 1).min(4))))
            .collect();
        VariableConfig { min, max, terms }
    }
}

/// One row of the rule table: the output term for each φ term, given the previous output's term.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RuleRow {
    /// A term of the `prev` variable.
    pub prev: String,
    /// Output term names, one per `phi` term in the order of `phi.terms`.
    pub out: Vec<String>,
}

fn default_resolution() -> usize {
    201
}

/// One controller as data.
///
/// In a configuration file each of its five parts (`resolution`, `phi`, `prev`, `output`,
/// `rules`) may be left out and is then the default controller's ([`FuzzyParams`]); a variable
/// that is given must be whole (its universe and its terms), and the rule table must name its
/// terms (checked by [`FuzzyConfig::validate`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FuzzyConfig {
    /// Sample points of the output universe for the centroid, 3 … 100001. Default 201.
    #[serde(default = "default_resolution")]
    pub resolution: usize,
    /// First input: φ, the direction of minimum potential relative to the robot axis (rad).
    pub phi: VariableConfig,
    /// Second input: the controller's previous output (same unit as the output).
    pub prev: VariableConfig,
    /// The output (m/s).
    pub output: VariableConfig,
    /// One row per `prev` term.
    pub rules: Vec<RuleRow>,
}

fn rows(table: [(&str, [&str; 5]); 5]) -> Vec<RuleRow> {
    table
        .iter()
        .map(|(prev, out)| RuleRow {
            prev: (*prev).to_owned(),
            out: out.iter().map(|s| (*s).to_owned()).collect(),
        })
        .collect()
}

const SIGNED: [&str; 5] = ["NB", "NM", "Z", "PM", "PB"];
const SPEEDS: [&str; 5] = ["Z", "S", "M", "B", "VB"];

impl FuzzyConfig {
    /// The paper's heading controller (Table I) with Δω ∈ [−`delta_max`, `delta_max`] m/s.
    pub fn heading(delta_max: f64) -> Self {
        use std::f64::consts::FRAC_PI_2;
        FuzzyConfig {
            resolution: default_resolution(),
            phi: VariableConfig::five_even(-FRAC_PI_2, FRAC_PI_2, SIGNED),
            prev: VariableConfig::five_even(-delta_max, delta_max, SIGNED),
            output: VariableConfig::five_even(-delta_max, delta_max, SIGNED),
            rules: rows([
                ("NB", ["NB", "NM", "NM", "Z", "Z"]),
                ("NM", ["NB", "NM", "Z", "Z", "PM"]),
                ("Z", ["NM", "NM", "Z", "PM", "PM"]),
                ("PM", ["NM", "Z", "Z", "PM", "PB"]),
                ("PB", ["Z", "Z", "PM", "PM", "PB"]),
            ]),
        }
    }

    /// The paper's speed controller (Table II) with speeds in [0, `v_max`] m/s.
    pub fn speed(v_max: f64) -> Self {
        use std::f64::consts::FRAC_PI_2;
        FuzzyConfig {
            resolution: default_resolution(),
            phi: VariableConfig::five_even(-FRAC_PI_2, FRAC_PI_2, SIGNED),
            prev: VariableConfig::five_even(0.0, v_max, SPEEDS),
            output: VariableConfig::five_even(0.0, v_max, SPEEDS),
            rules: rows([
                ("VB", ["B", "VB", "VB", "VB", "B"]),
                ("B", ["M", "B", "VB", "B", "M"]),
                ("M", ["M", "B", "B", "B", "M"]),
                ("S", ["S", "M", "M", "M", "S"]),
                ("Z", ["Z", "S", "S", "S", "Z"]),
            ]),
        }
    }

    /// Checks the configuration; the error names the bad variable, term or rule.
    pub fn validate(&self) -> Result<(), FuzzyError> {
        FuzzyController::new(self).map(|_| ())
    }
}

/// Both controllers, as a configuration section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "FuzzyParamsDoc")]
pub struct FuzzyParams {
    /// The heading controller (φ, previous Δω → Δω). Default [`FuzzyConfig::heading`] with
    /// Δmax = 0.25 m/s.
    pub heading: FuzzyConfig,
    /// The speed controller (φ, previous speed → speed). Default [`FuzzyConfig::speed`] with
    /// vmax = 0.5 m/s.
    pub speed: FuzzyConfig,
}

/// `[fuzzy]` as a file may give it: each controller, and each of its parts, optional.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FuzzyParamsDoc {
    heading: Option<ControllerDoc>,
    speed: Option<ControllerDoc>,
}

/// `[fuzzy.heading]` or `[fuzzy.speed]` as a file may give it (`[fuzzy.heading] resolution =
/// 301` alone was refused for a missing `phi`).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ControllerDoc {
    resolution: Option<usize>,
    phi: Option<VariableConfig>,
    prev: Option<VariableConfig>,
    output: Option<VariableConfig>,
    rules: Option<Vec<RuleRow>>,
}

impl ControllerDoc {
    /// The controller: the parts given, the rest from `default`.
    fn over(self, default: FuzzyConfig) -> FuzzyConfig {
        FuzzyConfig {
            resolution: self.resolution.unwrap_or(default.resolution),
            phi: self.phi.unwrap_or(default.phi),
            prev: self.prev.unwrap_or(default.prev),
            output: self.output.unwrap_or(default.output),
            rules: self.rules.unwrap_or(default.rules),
        }
    }
}

impl From<FuzzyParamsDoc> for FuzzyParams {
    fn from(doc: FuzzyParamsDoc) -> Self {
        let FuzzyParams { heading, speed } = FuzzyParams::default();
        let over = |given: Option<ControllerDoc>, default| match given {
            Some(c) => c.over(default),
            None => default,
        };
        FuzzyParams {
            heading: over(doc.heading, heading),
            speed: over(doc.speed, speed),
        }
    }
}

impl Default for FuzzyParams {
    fn default() -> Self {
        FuzzyParams {
            heading: FuzzyConfig::heading(DEFAULT_DELTA_MAX),
            speed: FuzzyConfig::speed(DEFAULT_V_MAX),
        }
    }
}

impl FuzzyParams {
    /// Checks both controllers; the error says which one.
    pub fn validate(&self) -> Result<(), (&'static str, FuzzyError)> {
        self.heading.validate().map_err(|e| ("heading", e))?;
        self.speed.validate().map_err(|e| ("speed", e))
    }
}

/// A compiled input or output variable.
#[derive(Debug, Clone, PartialEq)]
struct Variable {
    min: f64,
    max: f64,
    n: usize,
    /// Trapezoids [a, b, c, d] (a triangle [a, b, c] is [a, b, b, c]).
    shapes: [[f64; 4]; MAX_TERMS],
}

impl Variable {
    fn compile(variable: &'static str, v: &VariableConfig) -> Result<Self, FuzzyError> {
        if !(v.min.is_finite() && v.max.is_finite() && v.min < v.max) {
            return Err(FuzzyError::Universe {
                variable,
                min: v.min,
                max: v.max,
            });
        }
        if v.terms.is_empty() || v.terms.len() > MAX_TERMS {
            return Err(FuzzyError::TermCount {
                variable,
                n: v.terms.len(),
                max: MAX_TERMS,
            });
        }
        let mut shapes = [[0.0; 4]; MAX_TERMS];
        for (i, t) in v.terms.iter().enumerate() {
            if t.name.is_empty() || v.terms[..i].iter().any(|u| u.name == t.name) {
                return Err(FuzzyError::TermName {
                    variable,
                    name: t.name.clone(),
                });
            }
            let shape_err = |reason| FuzzyError::Shape {
                variable,
                term: t.name.clone(),
                reason,
            };
            let p = match (t.tri, t.trap) {
                (Some([a, b, c]), None) => [a, b, b, c],
                (None, Some(p)) => p,
                _ => return Err(shape_err("needs exactly one of tri or trap")),
            };
            if !p.iter().all(|x| x.is_finite()) {
                return Err(shape_err("points must be finite"));
            }
            if !(p[0] <= p[1] && p[1] <= p[2] && p[2] <= p[3]) {
                return Err(shape_err("points must be in increasing order"));
            }
            if p[0] >= p[3] {
                return Err(shape_err("support must have a positive width"));
            }
            shapes[i] = p;
        }
        Ok(Variable {
            min: v.min,
            max: v.max,
            n: v.terms.len(),
            shapes,
        })
    }

    /// The input clamped to the universe; NaN becomes the midpoint.
    #[inline]
    fn clamp(&self, x: f64) -> f64 {
        if x.is_nan() {
            0.5 * (self.min + self.max)
        } else {
            x.clamp(self.min, self.max)
        }
    }

    #[inline]
    fn degrees(&self, x: f64) -> [f64; MAX_TERMS] {
        let mut d = [0.0; MAX_TERMS];
        for (di, p) in d.iter_mut().zip(&self.shapes[..self.n]) {
            *di = membership(p, x);
        }
        d
    }
}

/// Degree of `x` in the trapezoid `p`. Written so that mirrored terms give bit-identical degrees
/// at mirrored points.
#[inline]
fn membership(p: &[f64; 4], x: f64) -> f64 {
    if x < p[0] || x > p[3] {
        0.0
    } else if x < p[1] {
        (x - p[0]) / (p[1] - p[0])
    } else if x <= p[2] {
        1.0
    } else {
        (p[3] - x) / (p[3] - p[2])
    }
}

/// A Mamdani controller compiled from a [`FuzzyConfig`].
#[derive(Debug, Clone, PartialEq)]
pub struct FuzzyController {
    phi: Variable,
    prev: Variable,
    output: Variable,
    output_names: Vec<String>,
    /// Output term index of rule (prev term r, φ term c) at `r · phi.n + c`.
    rules: [u8; MAX_TERMS * MAX_TERMS],
    /// Sample points of the output universe.
    xs: Vec<f64>,
    /// Output term degrees at the sample points, term-major: `t · xs.len() + k`.
    samples: Vec<f64>,
    /// For each output term, the first and last sample index where its degree is not 0.
    support: [(usize, usize); MAX_TERMS],
}

impl FuzzyController {
    /// Compiles `config`; the error names the bad variable, term or rule.
    pub fn new(config: &FuzzyConfig) -> Result<Self, FuzzyError> {
        let (lo, hi) = RESOLUTION_RANGE;
        if !(lo..=hi).contains(&config.resolution) {
            return Err(FuzzyError::Resolution {
                value: config.resolution,
                min: lo,
                max: hi,
            });
        }
        let phi = Variable::compile("phi", &config.phi)?;
        let prev = Variable::compile("prev", &config.prev)?;
        let output = Variable::compile("output", &config.output)?;
        if config.rules.len() != prev.n {
            return Err(FuzzyError::RuleRows {
                expected: prev.n,
                found: config.rules.len(),
            });
        }
        let mut rules = [0u8; MAX_TERMS * MAX_TERMS];
        let mut seen = [false; MAX_TERMS];
        for row in &config.rules {
            let r = config
                .prev
                .terms
                .iter()
                .position(|t| t.name == row.prev)
                .filter(|&r| !seen[r])
                .ok_or_else(|| FuzzyError::RowLabel {
                    name: row.prev.clone(),
                })?;
            seen[r] = true;
            if row.out.len() != phi.n {
                return Err(FuzzyError::RowLength {
                    prev: row.prev.clone(),
                    expected: phi.n,
                    found: row.out.len(),
                });
            }
            for (c, name) in row.out.iter().enumerate() {
                let t = config
                    .output
                    .terms
                    .iter()
                    .position(|t| &t.name == name)
                    .ok_or_else(|| FuzzyError::UnknownOutputTerm {
                        prev: row.prev.clone(),
                        phi: config.phi.terms[c].name.clone(),
                        name: name.clone(),
                    })?;
                rules[r * phi.n + c] = t as u8;
            }
        }
        // Sample points from the midpoint out, so that a universe symmetric about 0 has sample
        // points that are exact negatives of each other.
        let n = config.resolution;
        let n1 = (n - 1) as f64;
        let mid = 0.5 * (output.min + output.max);
        let half = 0.5 * (output.max - output.min);
        let xs: Vec<f64> = (0..n)
            .map(|k| mid + half * ((2.0 * k as f64 - n1) / n1))
            .collect();
        let mut samples = Vec::with_capacity(n * output.n);
        for p in &output.shapes[..output.n] {
            samples.extend(xs.iter().map(|&x| membership(p, x)));
        }
        let mut support = [(0, 0); MAX_TERMS];
        for (t, sup) in support[..output.n].iter_mut().enumerate() {
            let on = |k: &usize| samples[t * n + k] > 0.0;
            // A term that no sample point sees never contributes: an empty range.
            *sup = match ((0..n).find(on), (0..n).rev().find(on)) {
                (Some(lo), Some(hi)) => (lo, hi),
                _ => (1, 0),
            };
        }
        Ok(FuzzyController {
            support,
            output_names: config.output.terms.iter().map(|t| t.name.clone()).collect(),
            phi,
            prev,
            output,
            rules,
            xs,
            samples,
        })
    }

    /// The crisp output for φ and the previous output (see the module docs).
    pub fn evaluate(&self, phi: f64, prev: f64) -> f64 {
        let d_phi = self.phi.degrees(self.phi.clamp(phi));
        let d_prev = self.prev.degrees(self.prev.clamp(prev));
        // MAX over the rules of each output term of the MIN of their inputs' degrees.
        let mut clip = [0.0f64; MAX_TERMS];
        for (r, &dr) in d_prev[..self.prev.n].iter().enumerate() {
            if dr == 0.0 {
                continue;
            }
            for (c, &dc) in d_phi[..self.phi.n].iter().enumerate() {
                let t = self.rules[r * self.phi.n + c] as usize;
                clip[t] = clip[t].max(dr.min(dc));
            }
        }
        let mut active = [(0usize, 0.0f64); MAX_TERMS];
        let mut n_active = 0;
        // PERF: only the sample points under an active term can carry weight.
        let (mut k_lo, mut k_hi) = (usize::MAX, 0);
        for (t, &w) in clip[..self.output.n].iter().enumerate() {
            let (lo, hi) = self.support[t];
            if w > 0.0 && lo <= hi {
                active[n_active] = (t, w);
                n_active += 1;
                k_lo = k_lo.min(lo);
                k_hi = k_hi.max(hi);
            }
        }
        let active = &active[..n_active];
        let (mut num, mut den) = (0.0, 0.0);
        let n = self.xs.len();
        // PERF: the aggregate is built a chunk of sample points at a time, one active term after
        // the other over its contiguous degrees (vector min/max), then summed in sample order as
        // before, so the sums are bit-identical. Degrees and clip levels are never NaN and never
        // −0, so the comparisons below pick the same values as `f64::min` and `f64::max`.
        const CHUNK: usize = 64;
        let mut k0 = k_lo;
        while n_active > 0 && k0 <= k_hi {
            let k1 = (k0 + CHUNK).min(k_hi + 1);
            let mut agg = [0.0f64; CHUNK];
            let agg = &mut agg[..k1 - k0];
            for &(t, w) in active {
                for (m, &d) in agg.iter_mut().zip(&self.samples[t * n + k0..t * n + k1]) {
                    let v = if d < w { d } else { w };
                    *m = if v > *m { v } else { *m };
                }
            }
            for (&x, &m) in self.xs[k0..k1].iter().zip(agg.iter()) {
                num += x * m;
                den += m;
            }
            k0 = k1;
        }
        if den > 0.0 {
            num / den
        } else {
            self.output.clamp(prev)
        }
    }

    /// The output universe (min, max).
    pub fn output_universe(&self) -> (f64, f64) {
        (self.output.min, self.output.max)
    }

    /// The name of the output term with the highest degree at `y` (the first of equals), or
    /// `None` when no term covers `y`.
    pub fn strongest_output_term(&self, y: f64) -> Option<&str> {
        let d = self.output.degrees(y);
        let (best, &deg) = d[..self.output.n]
            .iter()
            .enumerate()
            .fold(
                (0, &0.0),
                |acc, (i, v)| if *v > *acc.1 { (i, v) } else { acc },
            );
        (deg > 0.0).then(|| self.output_names[best].as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn peak(t: &TermConfig) -> f64 {
        match (t.tri, t.trap) {
            (Some([_, b, _]), None) => b,
            (None, Some([_, b, c, _])) => 0.5 * (b + c),
            _ => unreachable!("the defaults have one shape per term"),
        }
    }

    /// Fires every rule of `table` (rows: prev term, then the output for φ = NB NM Z PM PB) at
    /// its terms' peaks and checks the output lands in the table's term.
    fn check_rules_fire_as_written(config: &FuzzyConfig, table: [[&str; 6]; 5]) -> usize {
        let ctl = FuzzyController::new(config).unwrap();
        let term = |v: &VariableConfig, name: &str| -> TermConfig {
            v.terms.iter().find(|t| t.name == name).unwrap().clone()
        };
        let mut n = 0;
        for row in table {
            let prev = peak(&term(&config.prev, row[0]));
            for (phi_name, want) in SIGNED.iter().zip(&row[1..]) {
                let phi = peak(&term(&config.phi, phi_name));
                let y = ctl.evaluate(phi, prev);
                assert_eq!(
                    ctl.strongest_output_term(y),
                    Some(*want),
                    "prev {} phi {phi_name} gave {y}",
                    row[0]
                );
                // Interior terms are symmetric triangles: the centroid is their peak.
                let [a, b, c] = term(&config.output, want).tri.unwrap();
                if a < b && b < c {
                    assert!((y - b).abs() < 1e-9, "{y} vs peak {b}");
                }
                n += 1;
            }
        }
        n
    }

    /// The centroid as first written: one sample point at a time, `f64::min`/`f64::max`.
    fn reference_evaluate(f: &FuzzyController, phi: f64, prev: f64) -> f64 {
        let d_phi = f.phi.degrees(f.phi.clamp(phi));
        let d_prev = f.prev.degrees(f.prev.clamp(prev));
        let mut clip = [0.0f64; MAX_TERMS];
        for (r, &dr) in d_prev[..f.prev.n].iter().enumerate() {
            for (c, &dc) in d_phi[..f.phi.n].iter().enumerate() {
                let t = f.rules[r * f.phi.n + c] as usize;
                clip[t] = clip[t].max(dr.min(dc));
            }
        }
        let n = f.xs.len();
        let (mut num, mut den) = (0.0, 0.0);
        for (k, &x) in f.xs.iter().enumerate() {
            let mut m = 0.0f64;
            for (t, &w) in clip[..f.output.n].iter().enumerate() {
                if w > 0.0 {
                    m = m.max(w.min(f.samples[t * n + k]));
                }
            }
            num += x * m;
            den += m;
        }
        if den > 0.0 {
            num / den
        } else {
            f.output.clamp(prev)
        }
    }

    #[test]
    fn evaluate_is_bit_identical_to_the_point_by_point_centroid() {
        for (f, p_lo, p_hi) in [
            (
                FuzzyController::new(&FuzzyConfig::heading(0.25)).unwrap(),
                -0.3,
                0.3,
            ),
            (
                FuzzyController::new(&FuzzyConfig::speed(0.5)).unwrap(),
                -0.1,
                0.6,
            ),
        ] {
            for i in 0..=60 {
                for j in 0..=40 {
                    let phi = -1.7 + 3.4 * i as f64 / 60.0;
                    let prev = p_lo + (p_hi - p_lo) * j as f64 / 40.0;
                    let (got, want) = (f.evaluate(phi, prev), reference_evaluate(&f, phi, prev));
                    assert_eq!(got.to_bits(), want.to_bits(), "φ {phi}, prev {prev}");
                }
            }
        }
    }

    #[test]
    fn every_rule_fires_as_written_at_its_terms_peaks() {
        // Tables I and II as printed in the paper (NOTES.md), rows in the paper's order.
        let table_1 = [
            ["NB", "NB", "NM", "NM", "Z", "Z"],
            ["NM", "NB", "NM", "Z", "Z", "PM"],
            ["Z", "NM", "NM", "Z", "PM", "PM"],
            ["PM", "NM", "Z", "Z", "PM", "PB"],
            ["PB", "Z", "Z", "PM", "PM", "PB"],
        ];
        let table_2 = [
            ["VB", "B", "VB", "VB", "VB", "B"],
            ["B", "M", "B", "VB", "B", "M"],
            ["M", "M", "B", "B", "B", "M"],
            ["S", "S", "M", "M", "M", "S"],
            ["Z", "Z", "S", "S", "S", "Z"],
        ];
        let n = check_rules_fire_as_written(&FuzzyConfig::heading(0.25), table_1)
            + check_rules_fire_as_written(&FuzzyConfig::speed(0.5), table_2);
        assert_eq!(n, 50);
    }

    #[test]
    fn spot_values_of_the_defaults() {
        let h = FuzzyController::new(&FuzzyConfig::heading(0.25)).unwrap();
        let s = FuzzyController::new(&FuzzyConfig::speed(0.5)).unwrap();
        assert!(h.evaluate(0.0, 0.0).abs() < 1e-15);
        // Minimum to the left: turn left.
        assert!(h.evaluate(0.5, 0.0) > 0.0);
        assert!(h.evaluate(-0.5, 0.0) < 0.0);
        // The shoulder term's centroid is 5/6 of the way out (up to the sampling).
        assert!((h.evaluate(FRAC_PI_2, 0.25) - 0.25 * 5.0 / 6.0).abs() < 2e-3);
        // From rest, straight ahead: S, a quarter of vmax.
        assert!((s.evaluate(0.0, 0.0) - 0.125).abs() < 1e-9);
        // Beyond the universe is clamped.
        assert_eq!(h.evaluate(10.0, 0.0), h.evaluate(FRAC_PI_2, 0.0));
        assert_eq!(s.evaluate(0.0, 9.0), s.evaluate(0.0, 0.5));
        // NaN is the midpoint.
        assert_eq!(h.evaluate(f64::NAN, 0.1), h.evaluate(0.0, 0.1));
        assert!(s.evaluate(f64::NAN, f64::NAN).is_finite());
    }

    #[test]
    fn heading_is_odd_and_speed_even_on_a_dense_sweep() {
        let h = FuzzyController::new(&FuzzyConfig::heading(0.25)).unwrap();
        let s = FuzzyController::new(&FuzzyConfig::speed(0.5)).unwrap();
        for i in 0..=160 {
            let phi = -2.0 + 4.0 * i as f64 / 160.0;
            for j in 0..=60 {
                let p = -0.3 + 0.6 * j as f64 / 60.0;
                let (a, b) = (h.evaluate(phi, p), h.evaluate(-phi, -p));
                assert!(
                    (a + b).abs() <= 1e-12,
                    "heading({phi}, {p}) = {a}, mirrored {b}"
                );
                let v = -0.1 + 0.7 * j as f64 / 60.0;
                let (a, b) = (s.evaluate(phi, v), s.evaluate(-phi, v));
                assert!(
                    (a - b).abs() <= 1e-12,
                    "speed({phi}, {v}) = {a}, mirrored {b}"
                );
            }
        }
    }

    #[test]
    fn no_rule_firing_holds_the_previous_output() {
        // φ terms with a gap around 0.
        let mut config = FuzzyConfig::heading(0.25);
        config.phi.terms = vec![
            TermConfig::trap("NB", -2.0, -2.0, -1.0, -0.5),
            TermConfig::tri("NM", -1.0, -0.6, -0.2),
            TermConfig::tri("Z", -0.1, -0.05, -0.01),
            TermConfig::tri("PM", 0.2, 0.6, 1.0),
            TermConfig::trap("PB", 0.5, 1.0, 2.0, 2.0),
        ];
        let ctl = FuzzyController::new(&config).unwrap();
        assert_eq!(ctl.evaluate(0.1, 0.07), 0.07);
        assert_eq!(ctl.evaluate(0.1, 3.0), 0.25);
        assert_eq!(ctl.evaluate(0.1, f64::NAN), 0.0);
        // Trapezoid plateau: PB fully on from 1.0 on, the row Z gives PM.
        assert!((ctl.evaluate(1.2, 0.0) - 0.125).abs() < 1e-9);
    }

    fn err(config: &FuzzyConfig) -> String {
        config.validate().unwrap_err().to_string()
    }

    #[test]
    fn config_errors_name_what_is_wrong() {
        let mut c = FuzzyConfig::heading(0.25);
        c.rules[1].out[2] = "ZZ".into();
        assert_eq!(
            err(&c),
            "rules: row prev = \"NM\", column phi = \"Z\": unknown output term \"ZZ\""
        );
        let mut c = FuzzyConfig::speed(0.5);
        c.rules[3].prev = "Small".into();
        assert_eq!(
            err(&c),
            "rules: row prev = \"Small\" is not a prev term or is given twice"
        );
        let mut c = FuzzyConfig::speed(0.5);
        c.rules[3].prev = "VB".into();
        assert!(err(&c).contains("\"VB\""));
        let mut c = FuzzyConfig::heading(0.25);
        c.rules.pop();
        assert_eq!(err(&c), "rules: 4 rows, expected one per prev term (5)");
        let mut c = FuzzyConfig::heading(0.25);
        c.rules[0].out.push("Z".into());
        assert_eq!(
            err(&c),
            "rules: row prev = \"NB\" has 6 entries, expected one per phi term (5)"
        );
        let c = FuzzyConfig::heading(0.0);
        assert!(err(&c).starts_with("variable prev: universe [-0, 0] is invalid"));
        let mut c = FuzzyConfig::heading(0.25);
        c.output.terms[3].name = "PB".into();
        assert_eq!(
            err(&c),
            "variable output: term name \"PB\" is empty or used twice"
        );
        let mut c = FuzzyConfig::heading(0.25);
        c.phi.terms[2].trap = Some([-0.1, 0.0, 0.0, 0.1]);
        assert_eq!(
            err(&c),
            "variable phi, term \"Z\": needs exactly one of tri or trap"
        );
        let mut c = FuzzyConfig::heading(0.25);
        c.phi.terms[1].tri = Some([0.0, -1.0, 1.0]);
        assert_eq!(
            err(&c),
            "variable phi, term \"NM\": points must be in increasing order"
        );
        let mut c = FuzzyConfig::heading(0.25);
        c.resolution = 1;
        assert!(err(&c).starts_with("resolution = 1"));
        let mut c = FuzzyConfig::speed(0.5);
        c.prev.terms.clear();
        assert_eq!(err(&c), "variable prev: 0 terms, between 1 and 9 allowed");
        let mut p = FuzzyParams::default();
        p.speed.output.min = f64::NAN;
        assert_eq!(p.validate().unwrap_err().0, "speed");
    }

    #[test]
    fn defaults_round_trip_through_toml_and_json() {
        let p = FuzzyParams::default();
        assert_eq!(p.validate(), Ok(()));
        let text = toml::to_string(&p).unwrap();
        assert_eq!(toml::from_str::<FuzzyParams>(&text).unwrap(), p);
        let json = serde_json::to_string(&p).unwrap();
        assert_eq!(serde_json::from_str::<FuzzyParams>(&json).unwrap(), p);
        // A missing section is the default, and so is a missing part of a given one; a
        // variable given is whole.
        let mut table = toml::Table::new();
        table.insert("speed".into(), toml::Value::try_from(&p.speed).unwrap());
        let only_speed = toml::to_string(&table).unwrap();
        let q: FuzzyParams = toml::from_str(&only_speed).unwrap();
        assert_eq!(q, p);
        let q: FuzzyParams = toml::from_str("[heading]\nresolution = 101").unwrap();
        let mut want = p.clone();
        want.heading.resolution = 101;
        assert_eq!(q, want);
        assert!(
            toml::from_str::<FuzzyParams>("[heading.prev]\nmin = 0.0\nmax = 1.0")
                .unwrap_err()
                .to_string()
                .contains("missing field `terms`")
        );
        let e = toml::from_str::<FuzzyParams>("[steering]\nresolution = 101").unwrap_err();
        assert!(e.to_string().contains("steering"));
    }
}
