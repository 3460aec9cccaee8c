//! The replay buffer's file: little-endian binary, written whole and read back with every
//! length checked (`docs/world-model.md`).

use super::{Episode, Replay, ReplayError};
use std::io::{Read, Write};
use std::path::Path;

impl Replay {
    /// Scan-only buffers (the layout every earlier buffer has).
    const MAGIC: &'static [u8; 8] = b"VXSRPL01";
    /// Buffers whose observations carry features: the header adds the feature count and
    /// each episode its features after the scans.
    const MAGIC_FEATURES: &'static [u8; 8] = b"VXSRPL02";

    /// Writes the buffer to `path` (little-endian binary, see `docs/world-model.md`).
    pub fn save(&self, path: &Path) -> Result<(), ReplayError> {
        let io = |source| ReplayError::Io {
            path: path.display().to_string(),
            source,
        };
        let f = std::fs::File::create(path).map_err(io)?;
        let mut w = std::io::BufWriter::new(f);
        let mut buf = Vec::with_capacity(1 << 16);
        if self.features == 0 {
            buf.extend_from_slice(Self::MAGIC);
            buf.extend_from_slice(&(self.beams as u64).to_le_bytes());
        } else {
            buf.extend_from_slice(Self::MAGIC_FEATURES);
            buf.extend_from_slice(&(self.beams as u64).to_le_bytes());
            buf.extend_from_slice(&(self.features as u64).to_le_bytes());
        }
        for v in [self.capacity as u64, self.added, self.episodes.len() as u64] {
            buf.extend_from_slice(&v.to_le_bytes());
        }
        w.write_all(&buf).map_err(io)?;
        for ep in &self.episodes {
            buf.clear();
            buf.extend_from_slice(&(ep.steps() as u64).to_le_bytes());
            buf.push(ep.terminated as u8);
            for s in ep.scans_mm.iter().chain(&ep.features_q) {
                buf.extend_from_slice(&s.to_le_bytes());
            }
            for a in &ep.prev_action {
                buf.extend_from_slice(&a[0].to_le_bytes());
                buf.extend_from_slice(&a[1].to_le_bytes());
            }
            for r in &ep.reward {
                buf.extend_from_slice(&r.to_le_bytes());
            }
            w.write_all(&buf).map_err(io)?;
        }
        w.flush().map_err(io)
    }

    /// Reads a buffer written by [`Replay::save`].
    pub fn load(path: &Path) -> Result<Self, ReplayError> {
        let p = path.display().to_string();
        let mut bytes = Vec::new();
        std::fs::File::open(path)
            .and_then(|mut f| f.read_to_end(&mut bytes))
            .map_err(|source| ReplayError::Io {
                path: p.clone(),
                source,
            })?;
        let corrupt = |why: &str| ReplayError::Corrupt {
            path: p.clone(),
            why: why.into(),
        };
        let mut cur = Cursor { b: &bytes, i: 0 };
        let magic = cur.take(8).ok_or_else(|| corrupt("too short"))?;
        let with_features = if magic == Self::MAGIC {
            false
        } else if magic == Self::MAGIC_FEATURES {
            true
        } else {
            return Err(corrupt("not a replay file (bad magic)"));
        };
        let mut hdr = [0u64; 5];
        let fields = if with_features { 5 } else { 4 };
        for h in &mut hdr[..fields] {
            *h = cur.u64().ok_or_else(|| corrupt("truncated header"))?;
        }
        let [beams, features, capacity, added, n_eps] = if with_features {
            hdr
        } else {
            [hdr[0], 0, hdr[1], hdr[2], hdr[3]]
        };
        if beams == 0 || beams > 1 << 16 || features > 1 << 16 {
            return Err(corrupt("bad beam or feature count"));
        }
        let beams = beams as usize;
        let features = features as usize;
        let mut rb = Replay::with_features(beams, features, capacity as usize);
        for _ in 0..n_eps {
            let steps = cur.u64().ok_or_else(|| corrupt("truncated episode"))? as usize;
            let term = cur.take(1).ok_or_else(|| corrupt("truncated episode"))?[0];
            let need = steps
                .checked_mul((beams + features) * 2 + 12)
                .ok_or_else(|| corrupt("bad episode length"))?;
            if steps == 0 || term > 1 || need > cur.left() {
                return Err(corrupt("bad episode header"));
            }
            let sc = cur.take(steps * beams * 2).expect("checked");
            let scans_mm = sc
                .chunks_exact(2)
                .map(|c| u16::from_le_bytes([c[0], c[1]]))
                .collect();
            let fq = cur.take(steps * features * 2).expect("checked");
            let features_q = fq
                .chunks_exact(2)
                .map(|c| u16::from_le_bytes([c[0], c[1]]))
                .collect();
            let ac = cur.take(steps * 8).expect("checked");
            let f = |c: &[u8]| f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
            let prev_action = ac
                .chunks_exact(8)
                .map(|c| [f(&c[..4]), f(&c[4..])])
                .collect();
            let reward = cur
                .take(steps * 4)
                .expect("checked")
                .chunks_exact(4)
                .map(f)
                .collect();
            rb.episodes.push_back(Episode {
                beams,
                scans_mm,
                features,
                features_q,
                prev_action,
                reward,
                terminated: term == 1,
            });
        }
        if cur.left() != 0 {
            return Err(corrupt("trailing bytes"));
        }
        rb.added = added;
        rb.reindex();
        if rb.transitions > rb.capacity {
            return Err(corrupt("more transitions than the capacity"));
        }
        Ok(rb)
    }
}

struct Cursor<'a> {
    b: &'a [u8],
    i: usize,
}

impl<'a> Cursor<'a> {
    fn left(&self) -> usize {
        self.b.len() - self.i
    }
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let s = self.b.get(self.i..self.i.checked_add(n)?)?;
        self.i += n;
        Some(s)
    }
    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
}
