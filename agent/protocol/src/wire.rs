//! Plain values that messages are made of: a lattice cell and an optional value, both laid out
//! for shared memory (`#[repr(C)]`, no pointers) and converted to the controller's types at the
//! edge of every process.

use broker_free_ipc::ZeroCopySend;
use controller::Cell;

/// A lattice cell on the wire: radius `a^k`, angle `s·θ_b`. The same index types as
/// [`controller::Cell`], so no conversion can clamp or wrap an index.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend, zerocopy::TryFromBytes)]
pub struct WireCell {
    /// Radial index `k`.
    pub k: i32,
    /// Angular index `s` in `0..M`.
    pub s: u32,
}

impl From<Cell> for WireCell {
    fn from(c: Cell) -> Self {
        Self { k: c.k, s: c.s }
    }
}

impl From<WireCell> for Cell {
    fn from(c: WireCell) -> Self {
        Cell::new(c.k, c.s)
    }
}

/// `Option<T>` for shared memory (Rust's `Option` has no stable layout).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend, zerocopy::TryFromBytes)]
pub enum Maybe<T: ZeroCopySend + Copy> {
    /// No value.
    #[default]
    None,
    /// A value.
    Some(T),
}

impl<T: ZeroCopySend + Copy> Maybe<T> {
    /// As a Rust `Option`.
    pub fn get(self) -> Option<T> {
        match self {
            Self::None => None,
            Self::Some(v) => Some(v),
        }
    }
}

impl<T: ZeroCopySend + Copy> From<Option<T>> for Maybe<T> {
    fn from(o: Option<T>) -> Self {
        o.map_or(Self::None, Self::Some)
    }
}

/// An optional cell on the wire (`None`: no estimate).
pub type MaybeCell = Maybe<WireCell>;

impl MaybeCell {
    /// The controller's cell, if any.
    pub fn cell(self) -> Option<Cell> {
        self.get().map(Cell::from)
    }
}

impl From<Option<Cell>> for MaybeCell {
    fn from(o: Option<Cell>) -> Self {
        o.map(WireCell::from).into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_crosses_the_wire_unchanged_including_the_largest_angular_index() {
        for c in [
            Cell::new(-7, 0),
            Cell::new(3, 15),
            Cell::new(i32::MIN, u32::MAX),
        ] {
            assert_eq!(Cell::from(WireCell::from(c)), c);
            assert_eq!(MaybeCell::from(Some(c)).cell(), Some(c));
        }
        assert_eq!(MaybeCell::from(None::<Cell>).cell(), None);
        assert_eq!(MaybeCell::default().cell(), None);
    }
}
