//! The pairs of points within a range, by a hashed uniform grid (a cell list): O(n + pairs
//! examined) per query instead of n(n−1)/2 distance checks, with no allocation once the
//! grid has seen the largest `n`.
//!
//! # Method
//! Cells are squares of side `range`; a point's cell is `(⌊x/range⌋, ⌊y/range⌋)`. Two points
//! within `range` lie in the same or adjacent cells, so each point needs only the 3×3
//! block around its cell. Cells are hashed into a table of a power of two ≥ 2n buckets
//! (so the grid's size does not depend on how spread out the points are) and sorted into
//! buckets by a counting sort; a bucket may hold several cells, so every candidate's cell
//! is compared exactly.

use formation_core::nalgebra::Vector2;

/// A reusable cell list.
#[derive(Debug, Clone, Default)]
pub struct CellGrid {
    range: f64,
    mask: usize,
    /// Bucket start offsets into `items` (`len = buckets + 1`).
    start: Vec<u32>,
    /// Point indices sorted by bucket.
    items: Vec<u32>,
    /// Each point's cell.
    cells: Vec<(i64, i64)>,
    /// Each point's bucket.
    bucket: Vec<u32>,
}

fn hash(c: (i64, i64), mask: usize) -> usize {
    let h = (c.0 as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (c.1 as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    ((h ^ (h >> 29)) as usize) & mask
}

impl CellGrid {
    /// An empty grid.
    pub fn new() -> Self {
        Self::default()
    }

    /// Sorts `n` points (`point(i)`, finite) into cells of side `range` \[m\] > 0.
    /// Allocates only when `n` exceeds every earlier `n`.
    pub fn build(&mut self, n: usize, range: f64, point: impl Fn(usize) -> Vector2<f64>) {
        self.range = range;
        let buckets = (2 * n).next_power_of_two().max(16);
        self.mask = buckets - 1;
        self.start.clear();
        self.start.resize(buckets + 1, 0);
        self.cells.clear();
        self.bucket.clear();
        for i in 0..n {
            let p = point(i);
            // `as` saturates, so huge coordinates cannot overflow
            let c = ((p.x / range).floor() as i64, (p.y / range).floor() as i64);
            let b = hash(c, self.mask);
            self.cells.push(c);
            self.bucket.push(b as u32);
            self.start[b + 1] += 1;
        }
        for b in 0..buckets {
            self.start[b + 1] += self.start[b];
        }
        self.items.clear();
        self.items.resize(n, 0);
        // place by bucket, using `start[b]` as the cursor, then shift back
        for i in 0..n {
            let b = self.bucket[i] as usize;
            self.items[self.start[b] as usize] = i as u32;
            self.start[b] += 1;
        }
        for b in (1..=buckets).rev() {
            self.start[b] = self.start[b - 1];
        }
        self.start[0] = 0;
    }

    /// Calls `f(i, j)` once for every pair `i < j` of the built points whose distance is
    /// at most the grid's range (`point` as given to [`build`](Self::build)).
    pub fn for_each_pair(
        &self,
        point: impl Fn(usize) -> Vector2<f64>,
        mut f: impl FnMut(usize, usize),
    ) {
        let r2 = self.range * self.range;
        for i in 0..self.cells.len() {
            let (cx, cy) = self.cells[i];
            let pi = point(i);
            let mut seen = [(0i64, 0i64); 9];
            let mut count = 0;
            for dx in -1i64..=1 {
                for dy in -1i64..=1 {
                    let c = (cx.wrapping_add(dx), cy.wrapping_add(dy));
                    // at saturated coordinates neighbouring cells coincide: visit each once
                    if seen[..count].contains(&c) {
                        continue;
                    }
                    seen[count] = c;
                    count += 1;
                    let b = hash(c, self.mask);
                    for &j in &self.items[self.start[b] as usize..self.start[b + 1] as usize] {
                        let j = j as usize;
                        if j <= i || self.cells[j] != c {
                            continue;
                        }
                        if (pi - point(j)).norm_squared() <= r2 {
                            f(i, j);
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng, rngs::StdRng};

    #[test]
    fn finds_exactly_the_pairs_of_a_brute_force_search() {
        let mut rng = StdRng::seed_from_u64(7);
        let mut grid = CellGrid::new();
        for trial in 0..40 {
            let n = rng.random_range(0..120);
            let spread = [1.0, 5.0, 50.0, 1e4][trial % 4];
            let range = rng.random_range(0.2..3.0);
            let pts: Vec<Vector2<f64>> = (0..n)
                .map(|_| {
                    Vector2::new(
                        rng.random_range(-spread..spread),
                        rng.random_range(-spread..spread),
                    )
                })
                .collect();
            grid.build(n, range, |i| pts[i]);
            let mut found = Vec::new();
            grid.for_each_pair(|i| pts[i], |i, j| found.push((i, j)));
            found.sort_unstable();
            let mut brute = Vec::new();
            for i in 0..n {
                for j in i + 1..n {
                    if (pts[i] - pts[j]).norm() <= range {
                        brute.push((i, j));
                    }
                }
            }
            assert_eq!(found, brute, "trial {trial}: n {n}, range {range}");
        }
    }

    #[test]
    fn huge_coordinates_neither_panic_nor_double_count() {
        let pts = [
            Vector2::new(1e300, 1e300),
            Vector2::new(1e300, 1e300),
            Vector2::new(-1e300, 0.0),
        ];
        let mut grid = CellGrid::new();
        grid.build(3, 1.0, |i| pts[i]);
        let mut found = Vec::new();
        grid.for_each_pair(|i| pts[i], |i, j| found.push((i, j)));
        assert_eq!(found, vec![(0, 1)]);
    }
}
