//! The W-A* open list: an exact min-queue on (f, g, cell index), the order the Python oracle's
//! heap of tuples pops in, so searches expand the same cells in the same order.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// One open-list entry: f and g in cells of cost, the cell's linear index.
#[derive(Clone, Copy, Debug)]
pub(super) struct Entry {
    pub f: f64,
    pub g: f64,
    pub idx: u32,
}

impl Entry {
    /// The sort key. f and g are finite and >= 0 (sums of non-negative costs), so their bit
    /// patterns order as the values do: one integer comparison instead of two float ones.
    fn key(&self) -> (u128, u32) {
        (((self.f.to_bits() as u128) << 64) | self.g.to_bits() as u128, self.idx)
    }
}

impl PartialEq for Entry {
    fn eq(&self, o: &Self) -> bool {
        self.key() == o.key()
    }
}
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Entry {
    /// Reversed, so the max-heap `BinaryHeap` pops the smallest key first.
    fn cmp(&self, o: &Self) -> Ordering {
        o.key().cmp(&self.key())
    }
}

/// Buckets of width `1/INV_WIDTH` in f: only the lowest bucket is ordered, so the work touches a
/// few hundred entries instead of the whole open list. A bucket is sorted once when it comes up
/// (smallest last, popped off the end); what is pushed into it afterwards (a tenth of the pushes
/// in the pillar world) goes to a small heap, and a pop takes the smaller of the two. Because
/// the bucket number is monotone in f, the pop order is the same as one big heap's.
#[derive(Clone, Debug, Default)]
pub(super) struct OpenList {
    /// The current bucket as loaded, sorted so that its smallest entry is last.
    sorted: Vec<Entry>,
    /// Entries pushed into the current bucket after it was loaded.
    cur: BinaryHeap<Entry>,
    cur_bucket: i64,
    ring: Vec<Vec<Entry>>,
    ring_len: usize,
    /// Entries too far ahead for the ring (rare: huge risk costs).
    far: BinaryHeap<Entry>,
}

const RING: usize = 4096;
const INV_WIDTH: f64 = 16.0;

fn bucket(f: f64) -> i64 {
    (f * INV_WIDTH) as i64 // truncation is monotone (and saturating) too
}

impl OpenList {
    pub fn clear(&mut self) {
        self.sorted.clear();
        self.cur.clear();
        self.far.clear();
        self.ring.resize_with(RING, Vec::new);
        self.ring.iter_mut().for_each(Vec::clear);
        self.ring_len = 0;
        self.cur_bucket = i64::MIN;
    }

    pub fn push(&mut self, e: Entry) {
        let b = bucket(e.f);
        if b <= self.cur_bucket {
            self.cur.push(e);
        } else if b < self.cur_bucket.saturating_add(RING as i64) {
            self.ring[(b as usize) & (RING - 1)].push(e);
            self.ring_len += 1;
        } else {
            self.far.push(e);
        }
    }

    /// The smallest entry; `live` says whether an entry still holds its node's current g
    /// (stale ones are dropped when their bucket is loaded).
    pub fn pop(&mut self, live: impl Fn(&Entry) -> bool) -> Option<Entry> {
        loop {
            // `Entry`'s order is reversed (greater = smaller key).
            match (self.sorted.last(), self.cur.peek()) {
                (Some(a), Some(b)) if a > b => return self.sorted.pop(),
                (_, Some(_)) => return self.cur.pop(),
                (Some(_), None) => return self.sorted.pop(),
                (None, None) => {}
            }
            // Advance to the lowest non-empty bucket among the ring and `far`.
            let mut next = self.far.peek().map(|e| bucket(e.f));
            if self.ring_len > 0 {
                let ring = (1..RING as i64)
                    .map(|d| self.cur_bucket.saturating_add(d))
                    .find(|&b| !self.ring[(b as usize) & (RING - 1)].is_empty());
                next = next.into_iter().chain(ring).min();
            }
            self.cur_bucket = next?;
            let end = self.cur_bucket.saturating_add(RING as i64);
            while let Some(e) = self.far.peek().copied().filter(|e| bucket(e.f) < end) {
                self.far.pop();
                self.ring[(bucket(e.f) as usize) & (RING - 1)].push(e);
                self.ring_len += 1;
            }
            let slot = (self.cur_bucket as usize) & (RING - 1);
            let mut items = std::mem::take(&mut self.ring[slot]);
            self.ring_len -= items.len();
            // Most duplicates were superseded long before their bucket comes
            // up; dropping them here keeps them out of the heap altogether.
            items.retain(&live);
            // Ascending in `Entry`'s reversed order: the smallest key last. Keys are unique
            // (a cell is pushed again only with a lower g), so the unstable sort is exact.
            items.sort_unstable();
            // Recycle the emptied vector's allocation as the slot's next one.
            self.ring[slot] = std::mem::replace(&mut self.sorted, items);
        }
    }
}
