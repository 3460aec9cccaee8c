//! Map loader on good and bad files; built-in maps match their generator.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use vxs_sim::mapgen;
use vxs_sim::{BuiltinEnv, OccupancyMap, World};

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vxs-map-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

const YAML: &str = "image: m.pgm\nresolution: 0.5\norigin: [-1.0, 2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";

#[test]
fn loads_p5_and_p2_with_origin_rows_and_unknown() {
    let d = tmpdir("good");
    // 3 x 2 image; top row: free, occupied, unknown; bottom row: free x3.
    let mut p5 = b"P5\n# comment\n3 2\n255\n".to_vec();
    p5.extend([254, 0, 205, 254, 254, 254]);
    write(&d, "m.pgm", &p5);
    let y = write(&d, "m.yaml", YAML.as_bytes());
    let m = OccupancyMap::load(&y).unwrap();
    assert_eq!((m.width(), m.height()), (3, 2));
    assert_eq!(m.origin(), [-1.0, 2.0]);
    // Row 0 is the bottom of the map: all free. Row 1 (top): free, occupied, unknown.
    assert_eq!(m.cells(), &[false, false, false, false, true, true]);
    assert_eq!(m.free_area(), 4.0 * 0.25);
    assert_eq!(m.cell_of(-0.9, 2.6), (0, 1));
    assert!(m.is_blocked(1, 1) && m.is_blocked(-1, 0) && !m.is_blocked(0, 1));

    // Same picture as ASCII P2 with maxval 15, and negate = 1 (white = occupied).
    write(&d, "a.pgm", b"P2\n3 2\n15\n0 15 8\n0 0 0\n");
    let ya = write(
        &d,
        "a.yaml",
        YAML.replace("m.pgm", "a.pgm")
            .replace("negate: 0", "negate: 1")
            .as_bytes(),
    );
    let a = OccupancyMap::load(&ya).unwrap();
    assert_eq!(a.cells(), m.cells());
}

fn err_of(dir: &Path, yaml: &str, pgm: Option<&[u8]>) -> String {
    if let Some(p) = pgm {
        write(dir, "m.pgm", p);
    }
    let y = write(dir, "m.yaml", yaml.as_bytes());
    OccupancyMap::load(&y).unwrap_err().to_string()
}

#[test]
fn bad_files_give_errors_naming_the_file_and_the_problem() {
    let d = tmpdir("bad");
    let e = OccupancyMap::load(&d.join("nope.yaml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("nope.yaml") && e.contains("cannot read"), "{e}");

    let e = err_of(
        &d,
        "image: m.pgm\norigin: [0, 0, 0]\n",
        Some(b"P5 1 1 255\n\xfe"),
    );
    assert!(e.contains("m.yaml") && e.contains("resolution"), "{e}");

    let e = err_of(&d, "image: [: oops", None);
    assert!(
        e.contains("m.yaml") && e.contains("invalid map YAML"),
        "{e}"
    );

    let e = err_of(&d, &YAML.replace("m.pgm", "missing.pgm"), None);
    assert!(
        e.contains("missing.pgm") && e.contains("cannot read"),
        "{e}"
    );

    let e = err_of(&d, YAML, Some(b"P5\n4 4\n255\n\xfe\xfe"));
    assert!(e.contains("m.pgm") && e.contains("truncated"), "{e}");

    let e = err_of(&d, YAML, Some(b"P7\n1 1\n255\n\xfe"));
    assert!(
        e.contains("m.pgm") && e.contains("expected PGM P2/P5, PPM P3/P6 or PNG"),
        "{e}"
    );

    let e = err_of(
        &d,
        &YAML.replace("0.5", "-0.5"),
        Some(b"P5\n1 1\n255\n\xfe"),
    );
    assert!(e.contains("m.yaml") && e.contains("resolution"), "{e}");

    let e = err_of(
        &d,
        &YAML.replace("0.196", "0.9"),
        Some(b"P5\n1 1\n255\n\xfe"),
    );
    assert!(e.contains("free_thresh"), "{e}");

    let e = err_of(&d, YAML, Some(b"P5\n2 1\n255\n\x00\x00"));
    assert!(e.contains("m.yaml") && e.contains("no free cells"), "{e}");
}

#[test]
fn map_without_room_for_the_robot_is_rejected() {
    // 1 x 1 m of free space inside walls: no point has 0.5 m clearance.
    let n = 30;
    let cells = (0..n * n)
        .map(|i| {
            let (x, y) = (i % n, i / n);
            !(5..25).contains(&x) || !(5..25).contains(&y)
        })
        .collect();
    let m = OccupancyMap::from_cells("tiny.yaml", n, n, 0.05, [0.0, 0.0], cells).unwrap();
    let e = World::new(Arc::new(m), 0.5).unwrap_err().to_string();
    assert!(
        e.contains("tiny.yaml") && e.contains("no free space for the robot"),
        "{e}"
    );
}

#[test]
fn builtin_maps_match_the_generator_and_spec_sizes() {
    for (env, gen, size) in [
        (BuiltinEnv::Simple, mapgen::simple(), (20.0, 20.0)),
        (BuiltinEnv::Complex, mapgen::complex(), (30.0, 30.0)),
        (BuiltinEnv::Maze, mapgen::maze(), (25.0, 30.0)),
        (BuiltinEnv::Dynamic, mapgen::complex(), (30.0, 30.0)),
    ] {
        let m = env.load_map().unwrap();
        assert_eq!(
            m.cells(),
            gen.cells(),
            "{}: run `vxs make-maps`",
            env.name()
        );
        assert_eq!(m.resolution(), 0.05);
        let w = m.width() as f64 * m.resolution();
        let h = m.height() as f64 * m.resolution();
        assert!((w - size.0).abs() < 1e-9 && (h - size.1).abs() < 1e-9);
    }
}
