//! Dense rectangular grids and their placement in the world frame.
//!
//! Convention (INTERFACES.md): in a map of H rows and cell size s, the cell at (row r, column c)
//! covers x ∈ [ox + c·s, ox + (c+1)·s), y ∈ [oy + (H−1−r)·s, oy + (H−r)·s), where (ox, oy) is the
//! world position of the map's lower-left corner. Row 0 is the top row, as in images and map files.

use serde::{Deserialize, Serialize};

/// A dense row-major grid of `T`, row 0 at the top.
///
/// Deserializing checks that the data has a cell for every row and column, so that a corrupt
/// snapshot is an error rather than a grid whose indexing fails later.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "GridParts<T>")]
pub struct Grid<T> {
    width: usize,
    height: usize,
    data: Vec<T>,
}

/// A grid as read, before its check.
#[derive(Deserialize)]
struct GridParts<T> {
    width: usize,
    height: usize,
    data: Vec<T>,
}

impl<T> TryFrom<GridParts<T>> for Grid<T> {
    type Error = String;

    fn try_from(p: GridParts<T>) -> Result<Grid<T>, String> {
        let n = p.data.len();
        match p.width.checked_mul(p.height) {
            Some(cells) if cells == n => Ok(Grid {
                width: p.width,
                height: p.height,
                data: p.data,
            }),
            _ => Err(format!(
                "a grid of {} × {} cells holds {n} values",
                p.width, p.height
            )),
        }
    }
}

impl<T: Clone> Grid<T> {
    /// A `width` × `height` grid filled with `fill`.
    pub fn new(width: usize, height: usize, fill: T) -> Self {
        Grid {
            width,
            height,
            data: vec![fill; width * height],
        }
    }
}

impl<T> Grid<T> {
    /// A grid from row-major data; `None` when the length does not match.
    pub fn from_vec(width: usize, height: usize, data: Vec<T>) -> Option<Self> {
        (data.len() == width * height).then_some(Grid {
            width,
            height,
            data,
        })
    }

    /// Number of columns.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Number of rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Number of cells.
    pub fn n_cells(&self) -> usize {
        self.data.len()
    }

    /// Flat index of (row, col); the caller keeps them in range.
    #[inline]
    pub fn idx(&self, row: usize, col: usize) -> usize {
        row * self.width + col
    }

    /// (row, col) of a flat index.
    #[inline]
    pub fn row_col(&self, idx: usize) -> (usize, usize) {
        (idx / self.width, idx % self.width)
    }

    /// The cell at (row, col), or `None` outside the grid.
    #[inline]
    pub fn get(&self, row: usize, col: usize) -> Option<&T> {
        (row < self.height && col < self.width).then(|| &self.data[row * self.width + col])
    }

    /// The cell at signed (row, col), or `None` outside the grid.
    #[inline]
    pub fn get_signed(&self, row: i64, col: i64) -> Option<&T> {
        if row < 0 || col < 0 {
            return None;
        }
        self.get(row as usize, col as usize)
    }

    /// Mutable access to the cell at (row, col), or `None` outside the grid.
    #[inline]
    pub fn get_mut(&mut self, row: usize, col: usize) -> Option<&mut T> {
        (row < self.height && col < self.width).then(|| &mut self.data[row * self.width + col])
    }

    /// All cells, row-major.
    pub fn data(&self) -> &[T] {
        &self.data
    }

    /// All cells, row-major, mutable.
    pub fn data_mut(&mut self) -> &mut [T] {
        &mut self.data
    }
}

/// Where a grid lies in the world: cell size and the world position of its lower-left corner.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    /// Edge length of a square cell in metres.
    pub cell_size: f64,
    /// World x of the left edge of column 0.
    pub origin_x: f64,
    /// World y of the bottom edge of the last row.
    pub origin_y: f64,
}

/// A known map: which cells are blocked, and where the map lies in the world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KnownMap {
    /// `true` = blocked cell.
    pub blocked: Grid<bool>,
    /// Placement in the world frame.
    pub placement: Placement,
}

impl KnownMap {
    /// The world position of the centre of cell (row, col).
    pub fn cell_center(&self, row: usize, col: usize) -> (f64, f64) {
        let s = self.placement.cell_size;
        let h = self.blocked.height();
        (
            self.placement.origin_x + (col as f64 + 0.5) * s,
            self.placement.origin_y + ((h - 1 - row) as f64 + 0.5) * s,
        )
    }

    /// The (row, col) of the cell that contains world point (x, y), or `None` outside the map.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let s = self.placement.cell_size;
        let h = self.blocked.height() as f64;
        let col = ((x - self.placement.origin_x) / s).floor();
        let row_from_bottom = ((y - self.placement.origin_y) / s).floor();
        let row = h - 1.0 - row_from_bottom;
        if !(col >= 0.0 && row >= 0.0 && col < self.blocked.width() as f64 && row < h) {
            return None;
        }
        Some((row as usize, col as usize))
    }

    /// True when (x, y) is outside the map or in a blocked cell.
    pub fn is_blocked_at(&self, x: f64, y: f64) -> bool {
        match self.cell_of(x, y) {
            Some((r, c)) => self.blocked.data()[self.blocked.idx(r, c)],
            None => true,
        }
    }

    /// World extent of the map: (x_min, y_min, x_max, y_max).
    pub fn extent(&self) -> (f64, f64, f64, f64) {
        let p = self.placement;
        (
            p.origin_x,
            p.origin_y,
            p.origin_x + self.blocked.width() as f64 * p.cell_size,
            p.origin_y + self.blocked.height() as f64 * p.cell_size,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cell_convention_matches_interfaces() {
        let map = KnownMap {
            blocked: Grid::new(4, 3, false),
            placement: Placement {
                cell_size: 0.5,
                origin_x: 0.0,
                origin_y: 0.0,
            },
        };
        // Row 0 is the top: y in [1.0, 1.5).
        assert_eq!(map.cell_of(0.1, 1.2), Some((0, 0)));
        assert_eq!(map.cell_of(1.9, 0.1), Some((2, 3)));
        assert_eq!(map.cell_of(2.0, 0.1), None);
        assert_eq!(map.cell_of(-0.01, 0.1), None);
        assert_eq!(map.cell_center(0, 0), (0.25, 1.25));
        assert!(map.is_blocked_at(5.0, 5.0));
    }

    #[test]
    fn a_grid_read_back_must_have_a_value_for_every_cell() {
        let g = Grid::new(3, 2, 7u8);
        let text = serde_json::to_string(&g).unwrap();
        assert_eq!(serde_json::from_str::<Grid<u8>>(&text).unwrap(), g);
        for bad in [
            r#"{"width":3,"height":2,"data":[1,2,3]}"#,
            r#"{"width":1000000,"height":1000000,"data":[]}"#,
            // A product past usize on 32-bit boards, a mismatch on 64-bit ones.
            r#"{"width":4294967295,"height":2,"data":[1]}"#,
        ] {
            let e = serde_json::from_str::<Grid<u8>>(bad)
                .unwrap_err()
                .to_string();
            assert!(e.contains("holds"), "{bad}: {e}");
        }
    }
}

/// An axis-aligned rectangle of cells in the navigator's global cell coordinates.
///
/// Global cell (ix, iy) covers x ∈ [ix·s, (ix+1)·s), y ∈ [iy·s, (iy+1)·s). Grids laid over a
/// `CellRect` are row-major with row 0 at the bottom: index = (iy − iy0)·width + (ix − ix0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct CellRect {
    /// Column of the left edge.
    pub ix0: i64,
    /// Row of the bottom edge.
    pub iy0: i64,
    /// Number of columns.
    pub width: usize,
    /// Number of rows.
    pub height: usize,
}

impl CellRect {
    /// Number of cells.
    pub fn n_cells(&self) -> usize {
        self.width * self.height
    }

    /// True when global cell (ix, iy) lies inside.
    #[inline]
    pub fn contains(&self, ix: i64, iy: i64) -> bool {
        self.idx(ix, iy).is_some()
    }

    /// Flat index of global cell (ix, iy), or `None` outside.
    #[inline]
    pub fn idx(&self, ix: i64, iy: i64) -> Option<usize> {
        let dx = ix.checked_sub(self.ix0)?;
        let dy = iy.checked_sub(self.iy0)?;
        if dx < 0 || dy < 0 || dx as u64 >= self.width as u64 || dy as u64 >= self.height as u64 {
            return None;
        }
        Some(dy as usize * self.width + dx as usize)
    }

    /// Global cell of a flat index.
    #[inline]
    pub fn cell(&self, idx: usize) -> (i64, i64) {
        (
            self.ix0 + (idx % self.width) as i64,
            self.iy0 + (idx / self.width) as i64,
        )
    }

    /// True when the flat index lies on the rectangle's border.
    pub fn on_border(&self, idx: usize) -> bool {
        let (c, r) = (idx % self.width, idx / self.width);
        c == 0 || r == 0 || c + 1 == self.width || r + 1 == self.height
    }

    /// The smallest rectangle containing both.
    pub fn union(&self, other: &CellRect) -> CellRect {
        let ix0 = self.ix0.min(other.ix0);
        let iy0 = self.iy0.min(other.iy0);
        let ix1 = (self.ix0 + self.width as i64).max(other.ix0 + other.width as i64);
        let iy1 = (self.iy0 + self.height as i64).max(other.iy0 + other.height as i64);
        CellRect {
            ix0,
            iy0,
            width: (ix1 - ix0) as usize,
            height: (iy1 - iy0) as usize,
        }
    }

    /// The rectangle grown by `margin` cells on every side.
    pub fn grown(&self, margin: usize) -> CellRect {
        CellRect {
            ix0: self.ix0 - margin as i64,
            iy0: self.iy0 - margin as i64,
            width: self.width + 2 * margin,
            height: self.height + 2 * margin,
        }
    }
}

/// How far from the origin, in cells along x or y, anything may lie: readings, robots and goals
/// beyond are refused, so that the cell arithmetic of spans, growth and padding never overflows
/// an i64.
pub const CELL_COORD_LIMIT: i64 = 1 << 61;

/// The global cell that contains world point (x, y) for cell size `s`.
#[inline]
pub fn cell_of_point(x: f64, y: f64, s: f64) -> (i64, i64) {
    ((x / s).floor() as i64, (y / s).floor() as i64)
}

/// The world position of the centre of global cell (ix, iy) for cell size `s`.
#[inline]
pub fn cell_center(ix: i64, iy: i64, s: f64) -> (f64, f64) {
    ((ix as f64 + 0.5) * s, (iy as f64 + 0.5) * s)
}
