//! Observation storage: rows of `dim` values (a state each, method §1: an `f32` feature vector
//! or an image tensor), held as `f32` or — when every value is exactly `k / 255` for an integer
//! `k` in `0..=255`, as Atari's scaled frames and CARLA's images are — as one byte `k` per value,
//! a quarter of the memory. The byte encoding is exact: decoding gives back the very `f32`
//! (bit for bit) that was stored, so a learner sees the same numbers either way; anything else
//! (a single value that is not `k / 255`, vector observations such as CartPole's) keeps `f32`.
//!
//! - [`Observations`]: the owned rows (demonstrations, the replay buffer); it picks the
//!   encoding itself ([`Observations::from_f32`], [`Observations::push`]).
//! - [`ObsSlice`]: a borrowed view of rows (what [`crate::batch::Labelled`] and
//!   [`crate::learner::TrainingSet`] hold); learners decode the rows of a mini-batch into their
//!   own `f32` buffer ([`ObsSlice::gather`], [`ObsSlice::extend_row`], [`ObsSlice::rows`]).
//! - [`NextStates`] and its view [`NextSlice`] ([`next`]): next states without repeating the
//!   following state (stored at episode ends only), read the same way.

pub mod next;

pub use next::{NextSlice, NextStates};

use std::borrow::Cow;
use std::ops::Range;

/// The value byte `k` stands for: `k as f32 / 255.0` (correctly rounded, as numpy's
/// `np.float32(k) / 255` and gymnasium's `AtariPreprocessing(scale_obs=True)` compute it).
const DECODE: [f32; 256] = {
    let mut t = [0.0f32; 256];
    let mut k = 0;
    while k < 256 {
        t[k] = k as f32 / 255.0;
        k += 1;
    }
    t
};

/// The byte that stands for `v` exactly (bit for bit), if there is one (see the module
/// docs).
#[inline]
pub fn encode_u8(v: f32) -> Option<u8> {
    let k = (v * 255.0).round();
    if (0.0..=255.0).contains(&k) {
        let k = k as u8;
        (DECODE[k as usize].to_bits() == v.to_bits()).then_some(k)
    } else {
        None
    }
}

/// The value byte `k` stands for (`k / 255`, see the module docs).
#[inline]
pub fn decode_u8(k: u8) -> f32 {
    DECODE[k as usize]
}

/// Whether every value of `values` is exactly `k / 255` for some byte `k` (so that
/// [`Observations::from_f32`] stores them as bytes).
pub fn is_u8_exact(values: &[f32]) -> bool {
    values.iter().all(|&v| encode_u8(v).is_some())
}

/// How an [`Observations`] holds its values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// Four-byte floats, as given.
    F32,
    /// One byte `k` per value, standing for `k / 255` ([`decode_u8`]).
    U8,
}

impl Encoding {
    /// How messages and reports name it (`"f32"`, `"u8/255"`).
    pub fn name(self) -> &'static str {
        match self {
            Self::F32 => "f32",
            Self::U8 => "u8/255",
        }
    }
}

#[derive(Debug, Clone)]
enum Values {
    F32(Vec<f32>),
    U8(Vec<u8>),
}

/// Rows of `dim` observation values, stored as `f32` or as exactly-decodable bytes (see the
/// module docs). Equality compares the values (as `f32 ==`), not the encoding.
#[derive(Debug, Clone)]
pub struct Observations {
    dim: usize,
    len: usize,
    values: Values,
}

impl Observations {
    /// No rows of `dim` values yet; bytes until a row that is not exactly `k / 255` arrives.
    pub fn new(dim: usize) -> Self {
        Self::with_capacity(dim, 0)
    }

    /// [`Observations::new`] with room for `rows` rows as bytes.
    pub fn with_capacity(dim: usize, rows: usize) -> Self {
        Self {
            dim,
            len: 0,
            values: Values::U8(Vec::with_capacity(dim.saturating_mul(rows))),
        }
    }

    /// `rows` rows of zeros (bytes: `0.0` is `0 / 255`), as zeroed memory that the operating
    /// system commits only as rows are written (a replay ring's slots).
    pub fn zeroed(dim: usize, rows: usize) -> Self {
        Self {
            dim,
            len: rows,
            values: Values::U8(vec![0; dim * rows]),
        }
    }

    /// The rows of `values` (row-major, a multiple of `dim` long), as bytes when every value is
    /// exactly `k / 255`, else as the `f32`s themselves.
    ///
    /// # Panics
    /// If `values.len()` is not a multiple of `dim` (or `dim` is 0 and `values` is not empty).
    pub fn from_f32(values: Vec<f32>, dim: usize) -> Self {
        let len = rows_of(values.len(), dim);
        let values = match values.iter().map(|&v| encode_u8(v)).collect() {
            Some(bytes) => Values::U8(bytes),
            None => Values::F32(values),
        };
        Self { dim, len, values }
    }

    /// The rows of `values` kept as `f32` whatever they hold (e.g. to compare a learner on
    /// the two encodings of the same set).
    ///
    /// # Panics
    /// As [`Observations::from_f32`].
    pub fn f32_only(values: Vec<f32>, dim: usize) -> Self {
        let len = rows_of(values.len(), dim);
        Self {
            dim,
            len,
            values: Values::F32(values),
        }
    }

    /// Rows of bytes, byte `k` standing for `k / 255`.
    ///
    /// # Panics
    /// As [`Observations::from_f32`].
    pub fn from_u8(bytes: Vec<u8>, dim: usize) -> Self {
        let len = rows_of(bytes.len(), dim);
        Self {
            dim,
            len,
            values: Values::U8(bytes),
        }
    }

    /// The number of rows.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The length of a row.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// How the values are held.
    pub fn encoding(&self) -> Encoding {
        match self.values {
            Values::F32(_) => Encoding::F32,
            Values::U8(_) => Encoding::U8,
        }
    }

    /// Bytes the values take (`len × dim × 4` as `f32`, `len × dim` as bytes; the capacity
    /// reserved beyond them is not counted).
    pub fn bytes(&self) -> usize {
        match &self.values {
            Values::F32(v) => v.len() * 4,
            Values::U8(v) => v.len(),
        }
    }

    /// The bytes, when the values are held as bytes.
    pub fn as_u8(&self) -> Option<&[u8]> {
        match &self.values {
            Values::U8(v) => Some(v),
            Values::F32(_) => None,
        }
    }

    /// The borrowed view of every row.
    pub fn view(&self) -> ObsSlice<'_> {
        ObsSlice {
            dim: self.dim,
            data: match &self.values {
                Values::F32(v) => Data::F32(v),
                Values::U8(v) => Data::U8(v),
            },
        }
    }

    /// Write row `i` into `out` (`dim` long). See [`ObsSlice::row_into`].
    pub fn row_into(&self, i: usize, out: &mut [f32]) {
        self.view().row_into(i, out)
    }

    /// Row `i` as `f32` (borrowed when stored as `f32`).
    pub fn row(&self, i: usize) -> Cow<'_, [f32]> {
        self.view().rows(i..i + 1)
    }

    /// Every value as `f32`, row-major.
    pub fn to_f32_vec(&self) -> Vec<f32> {
        self.view().rows(0..self.len).into_owned()
    }

    /// Append rows (row-major, a multiple of `dim` long); values that are not exactly `k / 255`
    /// turn the whole storage into `f32` (once, for good).
    ///
    /// # Panics
    /// If `rows.len()` is not a multiple of `dim`.
    pub fn extend_f32(&mut self, rows: &[f32]) {
        let added = rows_of(rows.len(), self.dim);
        if let Values::U8(bytes) = &mut self.values {
            let start = bytes.len();
            bytes.reserve(rows.len());
            for &v in rows {
                match encode_u8(v) {
                    Some(k) => bytes.push(k),
                    None => {
                        bytes.truncate(start);
                        self.widen();
                        break;
                    }
                }
            }
        }
        if let Values::F32(values) = &mut self.values {
            values.extend_from_slice(rows);
        }
        self.len += added;
    }

    /// Append one row (`dim` long); see [`Observations::extend_f32`].
    ///
    /// # Panics
    /// If `row.len() != dim`.
    pub fn push(&mut self, row: &[f32]) {
        assert_eq!(
            row.len(),
            self.dim,
            "a row of {} values into observations of {}",
            row.len(),
            self.dim
        );
        self.extend_f32(row);
    }

    /// Append the rows `range` of `other` (of the same `dim`), without a round trip through
    /// `f32` when both hold bytes.
    ///
    /// # Panics
    /// If the dimensions differ or `range` is out of bounds.
    pub fn extend_from(&mut self, other: ObsSlice<'_>, range: Range<usize>) {
        assert_eq!(self.dim, other.dim, "rows of another length");
        let d = self.dim;
        match (&mut self.values, other.data) {
            (Values::U8(mine), Data::U8(theirs)) => {
                mine.extend_from_slice(&theirs[range.start * d..range.end * d]);
                self.len += range.len();
            }
            _ => self.extend_f32(&other.rows(range)),
        }
    }

    /// Overwrite row `i` (`dim` long) with `row`; a row that is not exactly `k / 255` turns
    /// the storage into `f32`.
    ///
    /// # Panics
    /// If `i ≥ len()` or `row.len() != dim`.
    pub fn set_row(&mut self, i: usize, row: &[f32]) {
        let d = self.dim;
        assert!(i < self.len, "row {i} of {} rows", self.len);
        assert_eq!(
            row.len(),
            d,
            "a row of {} values for rows of {d}",
            row.len()
        );
        if let Values::U8(bytes) = &mut self.values {
            let target = &mut bytes[i * d..(i + 1) * d];
            // Encode first: a row that does not fit leaves the old bytes for `widen`.
            let mut fits = true;
            for &v in row {
                fits &= encode_u8(v).is_some();
            }
            if fits {
                for (b, &v) in target.iter_mut().zip(row) {
                    *b = encode_u8(v).expect("checked above");
                }
                return;
            }
            self.widen();
        }
        if let Values::F32(values) = &mut self.values {
            values[i * d..(i + 1) * d].copy_from_slice(row);
        }
    }

    /// Keep the first `rows` rows.
    pub fn truncate(&mut self, rows: usize) {
        let keep = rows.min(self.len) * self.dim;
        match &mut self.values {
            Values::F32(v) => v.truncate(keep),
            Values::U8(v) => v.truncate(keep),
        }
        self.len = rows.min(self.len);
    }

    /// The first row holding a NaN or infinite value, with that value (bytes never do).
    pub fn first_non_finite(&self) -> Option<(usize, f32)> {
        match &self.values {
            Values::U8(_) => None,
            Values::F32(v) => {
                let i = v.iter().position(|x| !x.is_finite())?;
                Some((i, v[i]))
            }
        }
    }

    /// Decode every byte to `f32` (the same values, four times the memory). The new values
    /// start as zeroed memory and only non-zero bytes are written (`0 / 255` is `0.0`, all
    /// zero bits), so that a large zeroed ring ([`Observations::zeroed`]) stays uncommitted
    /// memory until its rows are written.
    fn widen(&mut self) {
        if let Values::U8(bytes) = &self.values {
            let mut values = vec![0.0f32; bytes.len()];
            values.reserve(bytes.capacity() - bytes.len());
            for (v, &k) in values.iter_mut().zip(bytes) {
                if k != 0 {
                    *v = decode_u8(k);
                }
            }
            self.values = Values::F32(values);
        }
    }
}

impl PartialEq for Observations {
    fn eq(&self, other: &Self) -> bool {
        self.dim == other.dim && self.len == other.len && self.view().values_eq(other.view())
    }
}

/// Rows in `values` values of `dim` (`dim` 0 holds no values).
fn rows_of(values: usize, dim: usize) -> usize {
    if dim == 0 {
        assert!(values == 0, "{values} values in rows of length 0");
        return 0;
    }
    assert!(
        values.is_multiple_of(dim),
        "{values} values are not whole rows of {dim}"
    );
    values / dim
}

#[derive(Debug, Clone, Copy)]
enum Data<'a> {
    F32(&'a [f32]),
    U8(&'a [u8]),
}

/// A borrowed view of observation rows: of an [`Observations`] ([`Observations::view`]), or of
/// plain `f32` rows ([`ObsSlice::f32`], e.g. a mini-batch a learner gathered). Rows are read
/// as `f32` into the caller's buffers, decoding bytes on the way.
#[derive(Debug, Clone, Copy)]
pub struct ObsSlice<'a> {
    dim: usize,
    data: Data<'a>,
}

impl<'a> ObsSlice<'a> {
    /// Plain `f32` rows of `dim`, row-major. A trailing partial row is never read as a row
    /// ([`ObsSlice::len`] rounds down), but it counts in [`ObsSlice::num_values`], so that a
    /// caller can check the length.
    pub fn f32(values: &'a [f32], dim: usize) -> Self {
        Self {
            dim,
            data: Data::F32(values),
        }
    }

    /// No rows of `dim` values.
    pub fn empty(dim: usize) -> Self {
        Self::f32(&[], dim)
    }

    /// The number of (whole) rows.
    pub fn len(&self) -> usize {
        self.num_values().checked_div(self.dim).unwrap_or(0)
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The length of a row.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The number of values (`len × dim` for whole rows).
    pub fn num_values(&self) -> usize {
        match self.data {
            Data::F32(v) => v.len(),
            Data::U8(v) => v.len(),
        }
    }

    /// How the values are held.
    pub fn encoding(&self) -> Encoding {
        match self.data {
            Data::F32(_) => Encoding::F32,
            Data::U8(_) => Encoding::U8,
        }
    }

    /// The values, when they are held as `f32`.
    pub fn as_f32(&self) -> Option<&'a [f32]> {
        match self.data {
            Data::F32(v) => Some(v),
            Data::U8(_) => None,
        }
    }

    /// Write row `i` into `out`, which must be `dim` long.
    ///
    /// # Panics
    /// If `i ≥ len()` or `out.len() != dim`.
    pub fn row_into(&self, i: usize, out: &mut [f32]) {
        let d = self.dim;
        assert_eq!(out.len(), d, "a buffer of {} for a row of {d}", out.len());
        match self.data {
            Data::F32(v) => out.copy_from_slice(&v[i * d..(i + 1) * d]),
            Data::U8(v) => {
                for (o, &k) in out.iter_mut().zip(&v[i * d..(i + 1) * d]) {
                    *o = decode_u8(k);
                }
            }
        }
    }

    /// Append row `i` to `out`.
    ///
    /// # Panics
    /// If `i ≥ len()`.
    pub fn extend_row(&self, i: usize, out: &mut Vec<f32>) {
        let d = self.dim;
        match self.data {
            Data::F32(v) => out.extend_from_slice(&v[i * d..(i + 1) * d]),
            Data::U8(v) => out.extend(v[i * d..(i + 1) * d].iter().map(|&k| decode_u8(k))),
        }
    }

    /// Replace the content of `out` by the rows `indices`, in order, row-major
    /// (`indices.len() × dim` values): a mini-batch, decoded without allocating per row (`out`
    /// keeps its capacity from one batch to the next).
    ///
    /// # Panics
    /// If an index is `≥ len()`.
    pub fn gather(&self, indices: &[usize], out: &mut Vec<f32>) {
        out.clear();
        out.reserve(indices.len() * self.dim);
        for &i in indices {
            self.extend_row(i, out);
        }
    }

    /// The rows `range` as `f32`, row-major: borrowed when held as `f32`, decoded into a new
    /// vector when held as bytes (for chunked passes over a whole set).
    ///
    /// # Panics
    /// If `range` is out of bounds.
    pub fn rows(&self, range: Range<usize>) -> Cow<'a, [f32]> {
        let (a, b) = (range.start * self.dim, range.end * self.dim);
        match self.data {
            Data::F32(v) => Cow::Borrowed(&v[a..b]),
            Data::U8(v) => Cow::Owned(v[a..b].iter().map(|&k| decode_u8(k)).collect()),
        }
    }

    /// The view of rows `range` only.
    ///
    /// # Panics
    /// If `range` is out of bounds.
    pub fn slice(&self, range: Range<usize>) -> Self {
        let (a, b) = (range.start * self.dim, range.end * self.dim);
        Self {
            dim: self.dim,
            data: match self.data {
                Data::F32(v) => Data::F32(&v[a..b]),
                Data::U8(v) => Data::U8(&v[a..b]),
            },
        }
    }

    /// Whether row `i` is `row`, bit for bit.
    ///
    /// # Panics
    /// If `i ≥ len()`.
    pub fn row_eq_bits(&self, i: usize, row: &[f32]) -> bool {
        let d = self.dim;
        row.len() == d
            && match self.data {
                Data::F32(v) => v[i * d..(i + 1) * d]
                    .iter()
                    .zip(row)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                Data::U8(v) => v[i * d..(i + 1) * d]
                    .iter()
                    .zip(row)
                    .all(|(&k, b)| decode_u8(k).to_bits() == b.to_bits()),
            }
    }

    /// Whether both hold the same values (`f32 ==`, whatever the encodings).
    fn values_eq(&self, other: ObsSlice<'_>) -> bool {
        match (self.data, other.data) {
            (Data::U8(a), Data::U8(b)) => a == b,
            (Data::F32(a), Data::F32(b)) => a == b,
            (Data::U8(a), Data::F32(b)) | (Data::F32(b), Data::U8(a)) => {
                a.len() == b.len() && a.iter().zip(b).all(|(&k, &v)| decode_u8(k) == v)
            }
        }
    }
}

impl<'a> From<&'a Observations> for ObsSlice<'a> {
    fn from(obs: &'a Observations) -> Self {
        obs.view()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every byte's value, as numpy computes `np.float32(k) / 255` (correctly rounded
    /// division; checked here in f64, where the quotient's rounding to f32 is exact).
    fn frame_values() -> Vec<f32> {
        (0..=255u32).map(|k| (k as f64 / 255.0) as f32).collect()
    }

    #[test]
    fn every_k_over_255_round_trips_bit_for_bit() {
        let values = frame_values();
        // f64 division then rounding to f32 equals f32's correctly rounded division here.
        for (k, &v) in values.iter().enumerate() {
            assert_eq!(decode_u8(k as u8).to_bits(), v.to_bits(), "k = {k}");
            assert_eq!(encode_u8(v), Some(k as u8));
        }
        let obs = Observations::from_f32(values.clone(), 16);
        assert_eq!(obs.encoding(), Encoding::U8);
        assert_eq!((obs.len(), obs.dim(), obs.bytes()), (16, 16, 256));
        let back = obs.to_f32_vec();
        assert_eq!(
            back.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            values.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
    }

    #[test]
    fn one_value_off_the_grid_keeps_f32() {
        let base = frame_values();
        // The neighbours of an exact value, −0.0, values out of range, NaN and infinity.
        let v = decode_u8(77);
        let off = [
            f32::from_bits(v.to_bits() + 1),
            f32::from_bits(v.to_bits() - 1),
            -0.0,
            -1.0 / 255.0,
            256.0 / 255.0,
            2.0,
            0.5,
            f32::NAN,
            f32::INFINITY,
        ];
        for x in off {
            let mut values = base.clone();
            values[200] = x;
            let obs = Observations::from_f32(values.clone(), 8);
            assert_eq!(obs.encoding(), Encoding::F32, "{x:?}");
            assert_eq!(obs.bytes(), 256 * 4);
            let back = obs.to_f32_vec();
            assert_eq!(back[200].to_bits(), x.to_bits());
            assert!(!is_u8_exact(&values));
        }
        assert!(is_u8_exact(&base));
        // CartPole-like vectors stay f32.
        let cart = Observations::from_f32(vec![0.01, -0.2, 0.03, 0.4], 4);
        assert_eq!(cart.encoding(), Encoding::F32);
    }

    #[test]
    fn pushing_widens_once_and_keeps_every_value() {
        let mut obs = Observations::new(3);
        obs.push(&[0.0, 1.0, decode_u8(3)]);
        obs.push(&[decode_u8(9), decode_u8(10), decode_u8(11)]);
        assert_eq!(obs.encoding(), Encoding::U8);
        assert_eq!(obs.bytes(), 6);
        // A row whose middle value is off the grid: nothing of it leaks in as bytes.
        obs.push(&[decode_u8(1), 0.3, decode_u8(2)]);
        assert_eq!(obs.encoding(), Encoding::F32);
        obs.push(&[decode_u8(4), decode_u8(5), decode_u8(6)]);
        assert_eq!(obs.len(), 4);
        let want = [
            0.0,
            1.0,
            decode_u8(3),
            decode_u8(9),
            decode_u8(10),
            decode_u8(11),
            decode_u8(1),
            0.3,
            decode_u8(2),
            decode_u8(4),
            decode_u8(5),
            decode_u8(6),
        ];
        assert_eq!(obs.to_f32_vec(), want);
        assert_eq!(obs, Observations::f32_only(want.to_vec(), 3));
        assert_ne!(obs, Observations::f32_only(want[..9].to_vec(), 3));
        obs.truncate(2);
        assert_eq!(obs.to_f32_vec(), want[..6]);
    }

    #[test]
    fn set_row_overwrites_in_place_and_widens_when_needed() {
        let mut obs = Observations::zeroed(2, 3);
        assert_eq!((obs.encoding(), obs.bytes()), (Encoding::U8, 6));
        obs.set_row(1, &[decode_u8(200), 1.0]);
        assert_eq!(obs.encoding(), Encoding::U8);
        assert_eq!(obs.to_f32_vec(), [0.0, 0.0, decode_u8(200), 1.0, 0.0, 0.0]);
        obs.set_row(2, &[0.25, decode_u8(1)]);
        assert_eq!(obs.encoding(), Encoding::F32);
        assert_eq!(
            obs.to_f32_vec(),
            [0.0, 0.0, decode_u8(200), 1.0, 0.25, decode_u8(1)]
        );
    }

    #[test]
    fn gather_and_rows_equal_the_f32_rows() {
        // 40 rows of 6 frame values, and the same rows held as f32.
        let values: Vec<f32> = (0..240u32)
            .map(|i| decode_u8((i * 37 % 256) as u8))
            .collect();
        let bytes = Observations::from_f32(values.clone(), 6);
        let floats = Observations::f32_only(values.clone(), 6);
        assert_eq!(bytes.encoding(), Encoding::U8);
        assert_eq!(floats.encoding(), Encoding::F32);
        assert_eq!(bytes, floats);
        let indices = [39, 0, 7, 7, 21];
        let (mut a, mut b) = (vec![9.0; 3], Vec::new());
        bytes.view().gather(&indices, &mut a);
        floats.view().gather(&indices, &mut b);
        let want: Vec<f32> = indices
            .iter()
            .flat_map(|&i| values[i * 6..(i + 1) * 6].to_vec())
            .collect();
        assert_eq!(a, want);
        assert_eq!(b, want);
        assert!(matches!(floats.view().rows(0..2), Cow::Borrowed(_)));
        assert!(matches!(bytes.view().rows(0..2), Cow::Owned(_)));
        for x in [&bytes, &floats] {
            assert_eq!(&*x.view().rows(3..9), &values[18..54]);
            let mut row = [0.0; 6];
            x.row_into(5, &mut row);
            assert_eq!(row, values[30..36]);
            assert_eq!(&*x.row(5), &values[30..36]);
            assert_eq!(&*x.view().slice(5..7).rows(1..2), &values[36..42]);
        }
        // Appending a view's rows keeps bytes as bytes.
        let mut copy = Observations::new(6);
        copy.extend_from(bytes.view(), 2..5);
        assert_eq!((copy.encoding(), copy.len()), (Encoding::U8, 3));
        assert_eq!(copy.to_f32_vec(), values[12..30]);
    }

    #[test]
    fn a_plain_slice_reports_its_length_and_never_reads_a_partial_row() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        let s = ObsSlice::f32(&v, 2);
        assert_eq!((s.len(), s.num_values(), s.dim()), (2, 5, 2));
        assert_eq!(s.as_f32(), Some(&v[..]));
        assert!(ObsSlice::empty(3).is_empty());
        assert_eq!(ObsSlice::f32(&[], 0).len(), 0);
    }
}
