//! [`Rows`]: `n` observations of one width, row-major, the host side of `[N, width]`. The
//! width is the config's (`env.observation`), so observations are not a fixed-size array.

use std::ops::{Index, IndexMut};

/// `len()` rows of `width()` values each, stored row after row.
#[derive(Debug, Clone, PartialEq)]
pub struct Rows<T> {
    width: usize,
    data: Vec<T>,
}

impl<T: Copy> Rows<T> {
    /// No rows yet, of `width` values each.
    pub fn new(width: usize) -> Rows<T> {
        assert!(width > 0, "rows of width 0");
        Rows {
            width,
            data: Vec::new(),
        }
    }

    /// `n` rows of `value`.
    pub fn filled(n: usize, width: usize, value: T) -> Rows<T> {
        Rows::from_flat(width, vec![value; n * width])
    }

    /// Rows from their values, row after row; `data.len()` must be a multiple of `width`.
    pub fn from_flat(width: usize, data: Vec<T>) -> Rows<T> {
        assert!(width > 0, "rows of width 0");
        assert_eq!(
            data.len() % width,
            0,
            "{} values in rows of {width}",
            data.len()
        );
        Rows { width, data }
    }

    /// All values, row after row, to write in place.
    pub fn as_flat_mut(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// Values per row.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Rows.
    pub fn len(&self) -> usize {
        self.data.len() / self.width
    }

    /// No rows.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Appends one row (`row.len()` must be the width).
    pub fn push(&mut self, row: &[T]) {
        assert_eq!(
            row.len(),
            self.width,
            "a row of {} in rows of {}",
            row.len(),
            self.width
        );
        self.data.extend_from_slice(row);
    }

    /// Appends `other`'s rows (of the same width).
    pub fn extend(&mut self, other: &Rows<T>) {
        assert_eq!(
            other.width, self.width,
            "rows of {} onto rows of {}",
            other.width, self.width
        );
        self.data.extend_from_slice(&other.data);
    }

    /// The rows in order.
    pub fn iter(&self) -> std::slice::ChunksExact<'_, T> {
        self.data.chunks_exact(self.width)
    }

    /// Every value, row after row.
    pub fn as_flat(&self) -> &[T] {
        &self.data
    }

    /// Every value, row after row.
    pub fn into_flat(self) -> Vec<T> {
        self.data
    }

    /// Each value through `f`.
    pub fn map<U: Copy>(&self, f: impl Fn(T) -> U) -> Rows<U> {
        Rows {
            width: self.width,
            data: self.data.iter().map(|&x| f(x)).collect(),
        }
    }
}

impl<T> Index<usize> for Rows<T> {
    type Output = [T];
    fn index(&self, i: usize) -> &[T] {
        &self.data[i * self.width..(i + 1) * self.width]
    }
}

impl<T> IndexMut<usize> for Rows<T> {
    fn index_mut(&mut self, i: usize) -> &mut [T] {
        &mut self.data[i * self.width..(i + 1) * self.width]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_index_push_extend_and_map_by_their_width() {
        let mut r = Rows::new(3);
        assert!(r.is_empty());
        r.push(&[1.0, 2.0, 3.0]);
        r.push(&[4.0, 5.0, 6.0]);
        assert_eq!((r.len(), r.width()), (2, 3));
        assert_eq!(&r[1], &[4.0, 5.0, 6.0]);
        r[0][2] = 9.0;
        let mut s = Rows::filled(1, 3, 0.5);
        s.extend(&r);
        assert_eq!(s.as_flat(), &[0.5, 0.5, 0.5, 1.0, 2.0, 9.0, 4.0, 5.0, 6.0]);
        assert_eq!(s.map(|x: f64| x as f32 * 2.0)[2], [8.0f32, 10.0, 12.0]);
        assert_eq!(
            s.iter().map(|row| row[0]).collect::<Vec<_>>(),
            vec![0.5, 1.0, 4.0]
        );
    }

    #[test]
    #[should_panic(expected = "a row of 2 in rows of 3")]
    fn a_row_of_another_width_is_refused() {
        Rows::new(3).push(&[1.0, 2.0]);
    }
}
