//! Approximate-time pairing of colour and depth images by their header stamps, with
//! bounded queues: a message is paired with the waiting message of the other stream whose
//! stamp is nearest to its own, when that is within the tolerance; otherwise it waits,
//! and the oldest waiting message of a full queue is dropped. A pair drops every message
//! of either stream at or before it (they can only pair with older ones from now on).

use crate::msg::{Image, Time};
use std::collections::VecDeque;

/// Default tolerance between the stamps of a pair: 20 ms (less than a frame at 30 fps,
/// where colour and aligned depth of one frame carry stamps a few ms apart at most).
pub const DEFAULT_SLOP_S: f64 = 0.02;
/// Default length of each stream's waiting queue.
pub const DEFAULT_QUEUE: usize = 8;

/// The two waiting queues.
#[derive(Debug)]
pub struct Pairer {
    slop_ns: i64,
    cap: usize,
    colour: VecDeque<Image>,
    depth: VecDeque<Image>,
}

fn stamp(m: &Image) -> Time {
    m.header.stamp
}

impl Pairer {
    /// Pairs within `slop_s` seconds, keeping at most `queue` messages of each stream.
    pub fn new(slop_s: f64, queue: usize) -> Self {
        Self {
            slop_ns: (slop_s * 1e9).round() as i64,
            cap: queue.max(1),
            colour: VecDeque::new(),
            depth: VecDeque::new(),
        }
    }

    /// Messages waiting, colour and depth.
    pub fn waiting(&self) -> (usize, usize) {
        (self.colour.len(), self.depth.len())
    }

    /// A colour image arrives: the pair it completes, `(colour, depth)`, if any.
    pub fn push_colour(&mut self, c: Image) -> Option<(Image, Image)> {
        match self.take_nearest(Stream::Depth, stamp(&c)) {
            Some(d) => Some((c, d)),
            None => {
                push_bounded(&mut self.colour, c, self.cap);
                None
            }
        }
    }

    /// A depth image arrives: the pair it completes, `(colour, depth)`, if any.
    pub fn push_depth(&mut self, d: Image) -> Option<(Image, Image)> {
        match self.take_nearest(Stream::Colour, stamp(&d)) {
            Some(c) => Some((c, d)),
            None => {
                push_bounded(&mut self.depth, d, self.cap);
                None
            }
        }
    }

    /// Takes the message of `stream` nearest to `t` within the tolerance, dropping it and
    /// everything of both streams stamped at or before the pair.
    fn take_nearest(&mut self, stream: Stream, t: Time) -> Option<Image> {
        let q = match stream {
            Stream::Colour => &mut self.colour,
            Stream::Depth => &mut self.depth,
        };
        let t_ns = t.as_nanos();
        let (i, gap) = q
            .iter()
            .enumerate()
            .map(|(i, m)| (i, (stamp(m).as_nanos() - t_ns).abs()))
            .min_by_key(|&(_, g)| g)?;
        if gap > self.slop_ns {
            return None;
        }
        let m = q.remove(i)?;
        let newest = t_ns.max(stamp(&m).as_nanos());
        self.colour.retain(|x| stamp(x).as_nanos() > newest);
        self.depth.retain(|x| stamp(x).as_nanos() > newest);
        Some(m)
    }
}

enum Stream {
    Colour,
    Depth,
}

fn push_bounded(q: &mut VecDeque<Image>, m: Image, cap: usize) {
    if q.len() >= cap {
        q.pop_front();
    }
    q.push_back(m);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(ms: i64, tag: &str) -> Image {
        let mut m = Image::default();
        m.header.stamp = Time {
            sec: (ms / 1000) as i32,
            nanosec: ((ms % 1000) * 1_000_000) as u32,
        };
        m.encoding = tag.into();
        m
    }

    #[test]
    fn pairs_the_nearest_within_the_tolerance() {
        let mut p = Pairer::new(0.02, 8);
        assert!(p.push_colour(at(1000, "c1")).is_none());
        assert!(p.push_colour(at(1033, "c2")).is_none());
        // 1030 is 3 ms from c2 and 30 ms from c1: it pairs c2, and c1 goes
        let (c, d) = p.push_depth(at(1030, "d2")).unwrap();
        assert_eq!((c.encoding.as_str(), d.encoding.as_str()), ("c2", "d2"));
        assert_eq!(p.waiting(), (0, 0));
        // too far apart: both wait
        assert!(p.push_depth(at(2000, "d3")).is_none());
        assert!(p.push_colour(at(2100, "c4")).is_none());
        assert_eq!(p.waiting(), (1, 1));
        let (c, _) = p.push_depth(at(2110, "d4")).unwrap();
        assert_eq!(c.encoding, "c4");
        // d3 was older than the pair: dropped
        assert_eq!(p.waiting(), (0, 0));
    }

    #[test]
    fn queues_are_bounded() {
        let mut p = Pairer::new(0.001, 3);
        for i in 0..10 {
            assert!(p.push_colour(at(i * 100, "c")).is_none());
        }
        assert_eq!(p.waiting(), (3, 0));
        // the oldest went: 0 ms no longer pairs, 900 ms does
        assert!(p.push_depth(at(0, "d")).is_none());
        assert!(p.push_depth(at(900, "d")).is_some());
    }
}
