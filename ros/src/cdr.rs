//! A small CDR (XCDR1, as ROS 2's default RMWs write it) decoder and encoder for the
//! messages of [`crate::msg`], as found in ROS 2 bags (MCAP `cdr` message encoding).
//!
//! A serialised message starts with the 4-byte encapsulation header (`00 00` big endian,
//! `00 01` little endian, then two option bytes); each primitive is aligned to its size,
//! counted from the end of that header; strings are a `u32` length (NUL included), the
//! bytes and the NUL; sequences a `u32` count and the elements. Every read is bounds
//! checked: truncated or corrupted input is an [`CdrError`], never a panic.

use crate::msg::{
    Covariance, Header, LaserScanMsg, Odometry, Point, Pose, PoseWithCovariance, Quaternion, Time,
    Twist, TwistWithCovariance, Vector3,
};

/// Why a buffer is not a valid CDR message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CdrError {
    /// The data ends before the message does (`need` bytes at `offset`).
    Truncated {
        /// Offset of the read, from the start of the buffer.
        offset: usize,
        /// Bytes the read needed.
        need: usize,
    },
    /// The encapsulation header names a representation other than plain CDR.
    Encapsulation([u8; 2]),
    /// A string is not NUL-terminated UTF-8.
    BadString {
        /// Offset of the string's length, from the start of the buffer.
        offset: usize,
    },
    /// A sequence claims more elements than the data can hold.
    BadLength {
        /// Offset of the count, from the start of the buffer.
        offset: usize,
        /// The count.
        len: u32,
    },
}

impl std::fmt::Display for CdrError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CdrError::Truncated { offset, need } => write!(
                f,
                "CDR data ends early: {need} bytes needed at offset {offset}"
            ),
            CdrError::Encapsulation(id) => write!(
                f,
                "unsupported CDR encapsulation {:02x} {:02x} (expected 00 00 or 00 01, plain CDR)",
                id[0], id[1]
            ),
            CdrError::BadString { offset } => {
                write!(f, "string at offset {offset} is not NUL-terminated UTF-8")
            }
            CdrError::BadLength { offset, len } => write!(
                f,
                "sequence at offset {offset} claims {len} elements, more than the data holds"
            ),
        }
    }
}

impl std::error::Error for CdrError {}

/// Reads a CDR stream.
struct Reader<'b> {
    buf: &'b [u8],
    pos: usize,
    little: bool,
}

/// Bytes of the encapsulation header.
const HEADER: usize = 4;

impl<'b> Reader<'b> {
    fn new(buf: &'b [u8]) -> Result<Self, CdrError> {
        let id = buf.get(..2).ok_or(CdrError::Truncated {
            offset: 0,
            need: HEADER,
        })?;
        let little = match id {
            [0, 0] => false,
            [0, 1] => true,
            _ => return Err(CdrError::Encapsulation([id[0], id[1]])),
        };
        if buf.len() < HEADER {
            return Err(CdrError::Truncated {
                offset: 0,
                need: HEADER,
            });
        }
        Ok(Reader {
            buf,
            pos: HEADER,
            little,
        })
    }

    fn take<const N: usize>(&mut self) -> Result<[u8; N], CdrError> {
        let rel = self.pos - HEADER;
        let pad = (N - rel % N) % N;
        let start = self.pos + pad;
        let bytes = start
            .checked_add(N)
            .and_then(|end| self.buf.get(start..end))
            .ok_or(CdrError::Truncated {
                offset: start,
                need: N,
            })?;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        if !self.little {
            out.reverse();
        }
        self.pos = start + N;
        Ok(out)
    }

    fn u32(&mut self) -> Result<u32, CdrError> {
        self.take::<4>().map(u32::from_le_bytes)
    }

    fn i32(&mut self) -> Result<i32, CdrError> {
        self.take::<4>().map(i32::from_le_bytes)
    }

    fn f32(&mut self) -> Result<f32, CdrError> {
        self.take::<4>().map(f32::from_le_bytes)
    }

    fn f64(&mut self) -> Result<f64, CdrError> {
        self.take::<8>().map(f64::from_le_bytes)
    }

    fn string(&mut self) -> Result<String, CdrError> {
        let at = self.pos;
        let len = self.u32()? as usize;
        let bytes = self
            .pos
            .checked_add(len)
            .and_then(|end| self.buf.get(self.pos..end))
            .ok_or(CdrError::Truncated {
                offset: self.pos,
                need: len,
            })?;
        self.pos += len;
        match bytes.split_last() {
            Some((0, s)) => std::str::from_utf8(s)
                .map(str::to_owned)
                .map_err(|_| CdrError::BadString { offset: at }),
            // An empty string is written with length 1 (the NUL); some writers use 0.
            None => Ok(String::new()),
            Some(_) => Err(CdrError::BadString { offset: at }),
        }
    }

    fn f32_seq(&mut self) -> Result<Vec<f32>, CdrError> {
        let at = self.pos;
        let len = self.u32()?;
        // Checked before allocating: a corrupted count must not reserve gigabytes.
        if (len as usize).saturating_mul(4) > self.buf.len().saturating_sub(self.pos) {
            return Err(CdrError::BadLength { offset: at, len });
        }
        (0..len).map(|_| self.f32()).collect()
    }

    fn time(&mut self) -> Result<Time, CdrError> {
        Ok(Time {
            sec: self.i32()?,
            nanosec: self.u32()?,
        })
    }

    fn header(&mut self) -> Result<Header, CdrError> {
        Ok(Header {
            stamp: self.time()?,
            frame_id: self.string()?,
        })
    }

    fn xyz(&mut self) -> Result<[f64; 3], CdrError> {
        Ok([self.f64()?, self.f64()?, self.f64()?])
    }

    fn vector3(&mut self) -> Result<Vector3, CdrError> {
        let [x, y, z] = self.xyz()?;
        Ok(Vector3 { x, y, z })
    }

    fn covariance(&mut self) -> Result<Covariance, CdrError> {
        let mut c = [[0.0; 6]; 6];
        for v in c.iter_mut().flatten() {
            *v = self.f64()?;
        }
        Ok(c)
    }
}

/// Decodes a serialised `sensor_msgs/msg/LaserScan` (encapsulation header included).
pub fn decode_laser_scan(buf: &[u8]) -> Result<LaserScanMsg, CdrError> {
    let mut r = Reader::new(buf)?;
    Ok(LaserScanMsg {
        header: r.header()?,
        angle_min: r.f32()?,
        angle_max: r.f32()?,
        angle_increment: r.f32()?,
        time_increment: r.f32()?,
        scan_time: r.f32()?,
        range_min: r.f32()?,
        range_max: r.f32()?,
        ranges: r.f32_seq()?,
        intensities: r.f32_seq()?,
    })
}

/// Decodes a serialised `nav_msgs/msg/Odometry` (encapsulation header included).
pub fn decode_odometry(buf: &[u8]) -> Result<Odometry, CdrError> {
    let mut r = Reader::new(buf)?;
    let header = r.header()?;
    let child_frame_id = r.string()?;
    let [x, y, z] = r.xyz()?;
    let position = Point { x, y, z };
    let [qx, qy, qz] = r.xyz()?;
    let orientation = Quaternion {
        x: qx,
        y: qy,
        z: qz,
        w: r.f64()?,
    };
    let pose = PoseWithCovariance {
        pose: Pose {
            position,
            orientation,
        },
        covariance: r.covariance()?,
    };
    let twist = TwistWithCovariance {
        twist: Twist {
            linear: r.vector3()?,
            angular: r.vector3()?,
        },
        covariance: r.covariance()?,
    };
    Ok(Odometry {
        header,
        child_frame_id,
        pose,
        twist,
    })
}

/// Decodes a serialised `geometry_msgs/msg/Twist` (encapsulation header included).
pub fn decode_twist(buf: &[u8]) -> Result<Twist, CdrError> {
    let mut r = Reader::new(buf)?;
    Ok(Twist {
        linear: r.vector3()?,
        angular: r.vector3()?,
    })
}

/// Writes a little-endian CDR stream (for tests and tools that make bags).
struct Writer {
    buf: Vec<u8>,
}

impl Writer {
    fn new() -> Self {
        Writer {
            buf: vec![0, 1, 0, 0],
        }
    }

    fn put<const N: usize>(&mut self, b: [u8; N]) {
        while !(self.buf.len() - HEADER).is_multiple_of(N) {
            self.buf.push(0);
        }
        self.buf.extend_from_slice(&b);
    }

    fn string(&mut self, s: &str) {
        self.put((s.len() as u32 + 1).to_le_bytes());
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    fn f32_seq(&mut self, v: &[f32]) {
        self.put((v.len() as u32).to_le_bytes());
        for x in v {
            self.put(x.to_le_bytes());
        }
    }

    fn header(&mut self, h: &Header) {
        self.put(h.stamp.sec.to_le_bytes());
        self.put(h.stamp.nanosec.to_le_bytes());
        self.string(&h.frame_id);
    }

    fn f64s(&mut self, v: &[f64]) {
        for x in v {
            self.put(x.to_le_bytes());
        }
    }

    fn twist(&mut self, t: &Twist) {
        let (l, a) = (t.linear, t.angular);
        self.f64s(&[l.x, l.y, l.z, a.x, a.y, a.z]);
    }
}

/// Serialises a LaserScan as little-endian CDR (encapsulation header included).
pub fn encode_laser_scan(m: &LaserScanMsg) -> Vec<u8> {
    let mut w = Writer::new();
    w.header(&m.header);
    for x in [
        m.angle_min,
        m.angle_max,
        m.angle_increment,
        m.time_increment,
        m.scan_time,
        m.range_min,
        m.range_max,
    ] {
        w.put(x.to_le_bytes());
    }
    w.f32_seq(&m.ranges);
    w.f32_seq(&m.intensities);
    w.buf
}

/// Serialises an Odometry as little-endian CDR (encapsulation header included).
pub fn encode_odometry(m: &Odometry) -> Vec<u8> {
    let mut w = Writer::new();
    w.header(&m.header);
    w.string(&m.child_frame_id);
    let p = &m.pose.pose;
    let q = p.orientation;
    w.f64s(&[p.position.x, p.position.y, p.position.z, q.x, q.y, q.z, q.w]);
    w.f64s(m.pose.covariance.as_flattened());
    w.twist(&m.twist.twist);
    w.f64s(m.twist.covariance.as_flattened());
    w.buf
}

/// Serialises a Twist as little-endian CDR (encapsulation header included).
pub fn encode_twist(t: &Twist) -> Vec<u8> {
    let mut w = Writer::new();
    w.twist(t);
    w.buf
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan() -> LaserScanMsg {
        LaserScanMsg {
            header: Header {
                stamp: Time {
                    sec: 12,
                    nanosec: 500_000_000,
                },
                frame_id: "laser".into(),
            },
            angle_min: -2.35,
            angle_max: 2.35,
            angle_increment: 0.1,
            time_increment: 0.0,
            scan_time: 0.1,
            range_min: 0.05,
            range_max: 10.0,
            ranges: vec![1.0, f32::INFINITY, f32::NEG_INFINITY, 2.5],
            intensities: vec![],
        }
    }

    #[test]
    fn laser_scan_round_trips_with_known_layout() {
        let m = scan();
        let b = encode_laser_scan(&m);
        // header 4 + stamp 8 + "laser\0" (4 + 6) + pad 2 + 7 f32 + (4 + 16) + 4.
        assert_eq!(b.len(), 4 + 8 + 10 + 2 + 28 + 20 + 4);
        assert_eq!(&b[..4], &[0, 1, 0, 0]);
        let d = decode_laser_scan(&b).unwrap();
        assert_eq!(d.header, m.header);
        assert_eq!(d.ranges.len(), 4);
        assert_eq!(d.ranges[1], f32::INFINITY);
        assert_eq!(d.ranges[2], f32::NEG_INFINITY);
        assert_eq!(d.angle_min, -2.35);
    }

    #[test]
    fn odometry_and_twist_round_trip() {
        let mut o = Odometry::default();
        o.header.frame_id = "odom".into();
        o.child_frame_id = "base_link".into();
        o.pose.pose.position.x = 1.5;
        o.pose.pose.orientation = Quaternion::from_yaw(0.3);
        o.pose.covariance[5][5] = 0.25;
        o.twist.twist.angular.z = -0.5;
        let b = encode_odometry(&o);
        assert_eq!(decode_odometry(&b).unwrap(), o);
        let t = Twist::planar(0.2, -0.4);
        assert_eq!(decode_twist(&encode_twist(&t)).unwrap(), t);
    }

    #[test]
    fn big_endian_is_read() {
        // A Twist written big endian by hand: linear.x = 1.0, angular.z = -2.0.
        let mut b = vec![0, 0, 0, 0];
        for v in [1.0f64, 0.0, 0.0, 0.0, 0.0, -2.0] {
            b.extend_from_slice(&v.to_be_bytes());
        }
        let t = decode_twist(&b).unwrap();
        assert_eq!((t.linear.x, t.angular.z), (1.0, -2.0));
    }

    #[test]
    fn every_truncation_and_corruption_is_an_error() {
        let b = encode_laser_scan(&scan());
        for n in 0..b.len() {
            assert!(decode_laser_scan(&b[..n]).is_err(), "prefix {n}");
        }
        let o = encode_odometry(&Odometry::default());
        for n in 0..o.len() {
            assert!(decode_odometry(&o[..n]).is_err(), "prefix {n}");
        }
        // A count of 2^32 - 1 ranges must not allocate, only fail.
        let mut huge = b.clone();
        let at = 4 + 8 + 10 + 2 + 28;
        huge[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(
            decode_laser_scan(&huge),
            Err(CdrError::BadLength { .. })
        ));
        let mut xcdr2 = b.clone();
        xcdr2[1] = 7;
        assert_eq!(
            decode_laser_scan(&xcdr2),
            Err(CdrError::Encapsulation([0, 7]))
        );
        let mut no_nul = b;
        no_nul[4 + 8 + 4 + 5] = b'x';
        assert!(matches!(
            decode_laser_scan(&no_nul),
            Err(CdrError::BadString { .. })
        ));
    }
}
