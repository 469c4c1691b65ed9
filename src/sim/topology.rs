//! Contact-topology events: what changed between the zone sets just before
//! and just after a located topology change.
//!
//! Zones are matched by overlap on the periodic line; each connected group of
//! old and new zones is one event: a new zone alone was born, an old zone
//! alone vanished, several old zones in one new zone merged, one old zone in
//! several new zones split. Full contact (one zone covering the ring) opening
//! or closing is reported once per gap that opened or closed.

use serde::Serialize;

use super::layer::Zone;

/// Kind of a topology event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TopologyKind {
    Born,
    Vanished,
    Merged,
    Split,
    /// Full contact opened at a gap.
    Opened,
    /// The last gap closed: full contact.
    Closed,
    /// Several old and several new zones connected (not a single elementary change).
    Rearranged,
}

impl TopologyKind {
    pub fn as_str(self) -> &'static str {
        match self {
            TopologyKind::Born => "born",
            TopologyKind::Vanished => "vanished",
            TopologyKind::Merged => "merged",
            TopologyKind::Split => "split",
            TopologyKind::Opened => "opened",
            TopologyKind::Closed => "closed",
            TopologyKind::Rearranged => "rearranged",
        }
    }
}

/// One elementary change, located in lab coordinates in `[0, L)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TopologyEvent {
    pub kind: TopologyKind,
    pub location_m: f64,
}

/// Zone set of one instant.
#[derive(Debug, Clone, Copy)]
pub struct ZoneSet<'a> {
    pub zones: &'a [Zone],
    pub full_contact: bool,
}

fn overlaps(a: &Zone, b: &Zone, length_m: f64) -> bool {
    [-length_m, 0.0, length_m]
        .iter()
        .any(|&s| a.start_m.max(b.start_m + s) <= a.end_m.min(b.end_m + s))
}

fn centre(z: &Zone, length_m: f64) -> f64 {
    (0.5 * (z.start_m + z.end_m)).rem_euclid(length_m)
}

/// Midpoints of the gaps between consecutive zones (sorted by start).
fn gap_midpoints(zones: &[Zone], length_m: f64, out: &mut Vec<f64>) {
    let mut idx: Vec<usize> = (0..zones.len()).collect();
    idx.sort_by(|&a, &b| zones[a].start_m.total_cmp(&zones[b].start_m));
    for (k, &i) in idx.iter().enumerate() {
        let next = &zones[idx[(k + 1) % idx.len()]];
        let mut start = next.start_m;
        while start < zones[i].end_m {
            start += length_m;
        }
        out.push((0.5 * (zones[i].end_m + start)).rem_euclid(length_m));
    }
}

/// The elementary changes between `before` and `after`.
pub fn classify(before: ZoneSet, after: ZoneSet, length_m: f64) -> Vec<TopologyEvent> {
    let mut events = Vec::new();
    let mut gaps = Vec::new();
    match (before.full_contact, after.full_contact) {
        (true, true) => return events,
        (true, false) => {
            gap_midpoints(after.zones, length_m, &mut gaps);
            events.extend(gaps.iter().map(|&x| TopologyEvent {
                kind: TopologyKind::Opened,
                location_m: x,
            }));
            return events;
        }
        (false, true) => {
            gap_midpoints(before.zones, length_m, &mut gaps);
            events.extend(gaps.iter().map(|&x| TopologyEvent {
                kind: TopologyKind::Closed,
                location_m: x,
            }));
            return events;
        }
        (false, false) => {}
    }
    // Union-find over old (0..a) and new (a..a+b) zones.
    let (a, b) = (before.zones.len(), after.zones.len());
    let mut parent: Vec<usize> = (0..a + b).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for (i, zo) in before.zones.iter().enumerate() {
        for (j, zn) in after.zones.iter().enumerate() {
            if overlaps(zo, zn, length_m) {
                let (ri, rj) = (find(&mut parent, i), find(&mut parent, a + j));
                parent[ri] = rj;
            }
        }
    }
    let mut roots: Vec<usize> = (0..a + b).map(|i| find(&mut parent, i)).collect();
    let members = roots.clone();
    roots.sort_unstable();
    roots.dedup();
    for r in roots {
        let old: Vec<&Zone> = (0..a)
            .filter(|&i| members[i] == r)
            .map(|i| &before.zones[i])
            .collect();
        let new: Vec<&Zone> = (0..b)
            .filter(|&j| members[a + j] == r)
            .map(|j| &after.zones[j])
            .collect();
        let (kind, location_m) = match (old.len(), new.len()) {
            (0, 1) => (TopologyKind::Born, centre(new[0], length_m)),
            (1, 0) => (TopologyKind::Vanished, centre(old[0], length_m)),
            (1, 1) => continue,
            (o, 1) if o >= 2 => {
                let zs: Vec<Zone> = old.iter().map(|z| **z).collect();
                gaps.clear();
                gap_midpoints(&zs, length_m, &mut gaps);
                (
                    TopologyKind::Merged,
                    nearest_inside(new[0], &gaps, length_m),
                )
            }
            (1, n) if n >= 2 => {
                let zs: Vec<Zone> = new.iter().map(|z| **z).collect();
                gaps.clear();
                gap_midpoints(&zs, length_m, &mut gaps);
                (TopologyKind::Split, nearest_inside(old[0], &gaps, length_m))
            }
            _ => (
                TopologyKind::Rearranged,
                centre(new.first().or(old.first()).expect("non-empty"), length_m),
            ),
        };
        events.push(TopologyEvent { kind, location_m });
    }
    events.sort_by(|x, y| x.location_m.total_cmp(&y.location_m));
    events
}

/// The gap midpoint that lies inside `zone` (the gap that closed or opened).
fn nearest_inside(zone: &Zone, gaps: &[f64], length_m: f64) -> f64 {
    let inside = |x: f64| {
        [-length_m, 0.0, length_m]
            .iter()
            .any(|&s| x + s >= zone.start_m && x + s <= zone.end_m)
    };
    gaps.iter()
        .copied()
        .find(|&x| inside(x))
        .unwrap_or_else(|| centre(zone, length_m))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::layer::EdgeKind;

    fn z(s: f64, e: f64) -> Zone {
        Zone {
            start_m: s,
            end_m: e,
            start_kind: EdgeKind::Compression,
            end_kind: EdgeKind::Compression,
        }
    }

    fn set(zones: &[Zone]) -> ZoneSet<'_> {
        ZoneSet {
            zones,
            full_contact: false,
        }
    }

    #[test]
    fn elementary_changes() {
        let l = 1.0;
        let before = [z(0.1, 0.2), z(0.5, 0.6)];
        // Born at 0.8, across the wrap-around.
        let after = [z(0.1, 0.2), z(0.5, 0.6), z(0.95, 1.05)];
        let ev = classify(set(&before), set(&after), l);
        assert_eq!(ev.len(), 1);
        assert_eq!(ev[0].kind, TopologyKind::Born);
        assert!((ev[0].location_m - 0.0).abs() < 1e-12 || (ev[0].location_m - 1.0).abs() < 1e-12);
        // Vanished.
        let ev = classify(set(&after), set(&before), l);
        assert_eq!(ev[0].kind, TopologyKind::Vanished);
        // Merge of the two zones across the gap [0.2, 0.5].
        let merged = [z(0.1, 0.6)];
        let ev = classify(set(&before), set(&merged), l);
        assert_eq!(ev.len(), 1);
        assert_eq!(ev[0].kind, TopologyKind::Merged);
        assert!((ev[0].location_m - 0.35).abs() < 1e-12);
        // Split is the reverse.
        let ev = classify(set(&merged), set(&before), l);
        assert_eq!(ev[0].kind, TopologyKind::Split);
        assert!((ev[0].location_m - 0.35).abs() < 1e-12);
        // Full contact opening at two gaps.
        let full = [z(0.0, 1.0)];
        let opened = classify(
            ZoneSet {
                zones: &full,
                full_contact: true,
            },
            set(&before),
            l,
        );
        let locs: Vec<f64> = opened.iter().map(|e| e.location_m).collect();
        assert_eq!(opened.len(), 2);
        assert!(opened.iter().all(|e| e.kind == TopologyKind::Opened));
        assert!((locs[0] - 0.35).abs() < 1e-12 && (locs[1] - 0.85).abs() < 1e-12);
    }
}
