//! The command-line tool: `--help` on every command, a one-line reason and a
//! non-zero exit on error, and the report's rows as JSON (several names after
//! one flag, and the pool start, ramp-up and scaling of two-thread rows).

use std::path::PathBuf;
use std::process::{Command, Output};

fn volley(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_volley"))
        .args(args)
        .output()
        .expect("the volley binary runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn every_command_has_help() {
    for cmd in [
        "scenes", "stats", "render", "report", "rays", "trace", "export",
    ] {
        let out = volley(&[cmd, "--help"]);
        assert!(out.status.success(), "{cmd} --help");
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("Usage: volley"), "{cmd} --help: {text}");
    }
}

#[test]
fn errors_exit_non_zero_with_one_line() {
    let missing = scratch("no-such-scene.obj");
    for args in [
        vec![
            "report",
            "--scene",
            missing.to_str().unwrap(),
            "--runs",
            "5",
        ],
        vec![
            "report",
            "--scene",
            "flake",
            "--accel",
            "no-such-accelerator",
        ],
        vec!["report", "--scene", "flake", "--runs", "2"],
        vec!["stats", "--scene", "flake", "--leaf-size", "0"],
        vec![
            "stats",
            "--scene",
            "flake",
            "--accel",
            "bvh2-sah-sign-packet256x8p-wt",
            "--leaf-size",
            "8",
        ],
        vec![
            "report",
            "--scene",
            "flake",
            "--pool-start",
            "cold",
            "--ramp-up-ms",
            "3",
        ],
        vec!["report", "--scene", "flake", "--side-by-side", "0"],
        vec!["report", "--stress", "--side-by-side", "4"],
        vec![
            "render",
            "--scene",
            "flake",
            "--shade",
            "cost-lanes",
            "--out",
            "never-written.png",
        ],
        vec![
            "render",
            "--scene",
            "flake",
            "--shade",
            "cost-steps",
            "--cost-max",
            "0",
            "--out",
            "never-written.png",
        ],
    ] {
        let out = volley(&args);
        assert!(!out.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&out.stderr);
        let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
        assert_eq!(lines.len(), 1, "{args:?}: {err}");
        assert!(lines[0].starts_with("volley: error: "), "{args:?}: {err}");
        // The reason names the option at fault.
        if let Some(flag) = args.iter().find(|a| {
            a.starts_with("--ramp")
                || a.starts_with("--leaf")
                || a.starts_with("--side")
                || a.starts_with("--cost")
        }) {
            assert!(lines[0].contains(flag), "{args:?}: {err}");
        }
    }
}

#[test]
fn report_rows_as_json_with_pool_start() {
    let obj = scratch("tetrahedron.obj");
    std::fs::write(
        &obj,
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n",
    )
    .unwrap();
    let json = scratch("tetrahedron.json");
    let accels = ["bvh2-sah-sign-scalar-wt", "bvh2-sah-sign-packet16-wt"];
    // The cold runs measure one accelerator (two rows) at a time: the
    // batches still give every row, and each its scaling.
    // Lists as several values after one flag and as commas, alike.
    let joined = accels.join(",");
    let (spaced, commas) = (accels.to_vec(), vec![joined.as_str()]);
    for (pool_start, ramp_up, side_by_side) in [("hot", "2", "24"), ("cold", "0", "2")] {
        let hot = pool_start == "hot";
        let (accel_args, thread_args) = if hot {
            (&spaced, vec!["1,2"])
        } else {
            (&commas, vec!["1", "2"])
        };
        let mut args = vec!["report", "--scene", obj.to_str().unwrap()];
        args.extend(["--rays", "primary", "--accel"]);
        args.extend(accel_args.iter().copied());
        args.push("--threads");
        args.extend(thread_args);
        let out = volley(
            &[
                &args[..],
                &[
                    "--runs",
                    "5",
                    "--pool-start",
                    pool_start,
                    "--ramp-up-ms",
                    ramp_up,
                    "--side-by-side",
                    side_by_side,
                    "--json",
                    json.to_str().unwrap(),
                ],
            ]
            .concat(),
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let rows: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let rows = rows.as_array().unwrap();
        assert_eq!(rows.len(), 4);
        for (row, (accel, threads)) in rows.iter().zip(
            accels
                .iter()
                .flat_map(|a| [1u64, 2].into_iter().map(move |t| (*a, t))),
        ) {
            assert_eq!(row["accelerator"], *accel);
            assert_eq!(row["threads"], threads);
            assert_eq!(row["scene"], "tetrahedron");
            let expected = if threads == 1 { None } else { Some(pool_start) };
            assert_eq!(row["pool_start"].as_str(), expected, "{row}");
            assert_eq!(row["ramp_up_ms"].as_f64(), ramp_up.parse().ok(), "{row}");
            // Two-thread rows give their speedup over the one-thread row.
            assert_eq!(row["scaling"].is_f64(), threads == 2, "{row}");
            // Every lane and thread count gives the reference's hits here.
            assert_eq!(row["hitmiss_disagree"], 0.0, "{row}");
            assert_eq!(row["wrong_triangle"], 0.0, "{row}");
        }
    }
}

#[test]
fn stats_leaf_size_bounds_the_leaves() {
    for (leaf_size, expect_at_most) in [(None, 4.0), (Some("1"), 1.0), (Some("8"), 8.0)] {
        let mut args = vec!["stats", "--scene", "flake", "--json"];
        if let Some(n) = leaf_size {
            args.extend(["--leaf-size", n]);
        }
        let out = volley(&args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let rows: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        for row in rows.as_array().unwrap() {
            let max = row["max_leaf_size"].as_f64().unwrap();
            assert!(
                (1.0..=expect_at_most).contains(&max),
                "{leaf_size:?}: {row}"
            );
        }
    }
}

/// A cost image: the PNG is the image with its legend strip below, and
/// `--json` gives totals that agree with the image size.
#[test]
fn cost_images_write_a_png_and_json_totals() {
    let out_path = scratch("cost.png");
    let out = volley(&[
        "render",
        "--scene",
        "flake",
        "--accel",
        "bvh2-sah-sign-packet64x8-wt",
        "--shade",
        "cost-prims",
        "--width",
        "96",
        "--height",
        "64",
        "--json",
        "--out",
        out_path.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["rays"].as_u64(), Some(96 * 64), "{v}");
    let (sum, mean) = (v["sum"].as_f64().unwrap(), v["mean"].as_f64().unwrap());
    assert!(
        sum > 0.0 && (sum / (96.0 * 64.0) - mean).abs() < 1e-9,
        "{v}"
    );
    assert!(v["scale_max"].as_f64().unwrap() >= 1.0, "{v}");
    let img = image::open(&out_path).expect("a PNG").to_rgb8();
    assert_eq!(img.width(), 96);
    assert!(img.height() > 64, "a legend below the image");
}

/// `stats` on a scene of objects prints each object's choice and the
/// dielectric shortcut's proof; a ray set a scene cannot have is named.
#[test]
fn objects_say_what_they_chose_and_missing_ray_sets_are_named() {
    let out = volley(&[
        "stats",
        "--scene",
        "glass-table",
        "--accel",
        "objects-auto-wt",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let objects = rows[0]["objects"].as_array().unwrap();
    assert_eq!(objects.len(), 9, "8 objects and the whole scene");
    let glass = &objects[0];
    assert_eq!(glass["object"], "glass");
    let proof = glass["dielectric_shortcut"].as_str().unwrap();
    assert!(proof.starts_with("taken: closed"), "{proof}");
    for o in objects {
        let chosen = o["chosen"].as_str().unwrap();
        assert!(o[chosen].as_str().unwrap().contains("ns per ray"), "{o}");
    }
    let out = volley(&[
        "report",
        "--scene",
        "teapot.obj",
        "--rays",
        "refract",
        "--accel",
        "bvh2-sah-sign-scalar-wt",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    if err.contains("not found") {
        eprintln!("skipped the refract check: {err}");
        return;
    }
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains(
            "teapot: no refract rays: no primary ray hits an object marked as a dielectric"
        ),
        "{err}"
    );
}

#[test]
fn an_instanced_scene_exports_as_a_scene_file_and_traces_by_default() {
    let out = scratch("knots.scene");
    let run = volley(&[
        "export",
        "--scene",
        "knots-1e4",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{run:?}");
    let mesh = scratch("knots.knot.obj");
    assert!(mesh.is_file(), "the mesh is written beside the .scene file");
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(
        text.lines()
            .filter(|l| l.starts_with("instance knot matrix"))
            .count(),
        10_000
    );
    // The exported file is a scene wherever a scene name is taken; with no
    // accelerator named, stats builds the two-level one.
    let stats = volley(&["stats", "--scene", out.to_str().unwrap(), "--json"]);
    assert!(stats.status.success(), "{stats:?}");
    let rows: serde_json::Value = serde_json::from_slice(&stats.stdout).unwrap();
    assert_eq!(rows[0]["accelerator"], "objects-auto-wt", "{rows}");
    // An OBJ cannot hold it, and a one-level structure cannot trace it.
    let obj = scratch("knots.obj");
    let err = volley(&[
        "export",
        "--scene",
        "knots-1e4",
        "--out",
        obj.to_str().unwrap(),
    ]);
    assert!(!err.status.success());
    let line = String::from_utf8_lossy(&err.stderr);
    assert!(line.contains("give a path ending in .scene"), "{line}");
    assert_eq!(line.trim_end().lines().count(), 1, "{line}");
    let err = volley(&[
        "stats",
        "--scene",
        "knots-1e4",
        "--accel",
        "bvh2-sah-sign-scalar-wt",
    ]);
    assert!(!err.status.success());
    let line = String::from_utf8_lossy(&err.stderr);
    assert!(
        line.contains("10000 instances (819200000 triangles in all)"),
        "{line}"
    );
}

#[test]
fn an_exported_glass_table_keeps_its_dielectric_through_a_material_library() {
    let out = scratch("table.obj");
    let run = volley(&[
        "export",
        "--scene",
        "glass-table",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{run:?}");
    let mtl = std::fs::read_to_string(scratch("table.mtl")).unwrap();
    assert!(mtl.contains("illum 7"), "{mtl}");
    // Loaded back, the slab is a dielectric again and gets its shortcut.
    let stats = volley(&[
        "stats",
        "--scene",
        out.to_str().unwrap(),
        "--accel",
        "objects-auto-wt",
    ]);
    let text = String::from_utf8_lossy(&stats.stdout);
    assert!(stats.status.success(), "{stats:?}");
    assert!(text.contains("1 of 1 dielectrics"), "{text}");
}

#[test]
fn report_start_cost_writes_its_table_rows_and_figure() {
    let (json, plot) = (scratch("start.json"), scratch("start.svg"));
    let run = volley(&[
        "report",
        "--start-cost",
        "--sizes",
        "300,3000",
        "--scene",
        "glass-table",
        "--json",
        json.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{run:?}");
    let table = String::from_utf8_lossy(&run.stdout);
    // A header, then one line per structure for each soup and the scene.
    let structures = volley::accel::ObjectStructure::ALL.len();
    assert!(
        table
            .lines()
            .filter(|l| l.starts_with("soup ") || l.starts_with("glass-table "))
            .count()
            == 3 * structures,
        "{table}"
    );
    let rows: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(rows.as_array().unwrap().len(), 3 * structures);
    assert_eq!(rows[2 * structures]["origins"], "bounce");
    assert!(std::fs::read_to_string(&plot).unwrap().starts_with("<svg"));
    // What does not apply is refused in one line.
    for args in [
        &[
            "report",
            "--start-cost",
            "--accel",
            "bvh2-sah-sign-scalar-wt",
        ][..],
        &["report", "--start-cost", "--sizes", "0"][..],
        &[
            "report",
            "--start-cost",
            "--scene",
            "flake-spheres",
            "--sizes",
            "10",
        ][..],
    ] {
        let err = volley(args);
        assert!(!err.status.success(), "{args:?}");
        let line = String::from_utf8_lossy(&err.stderr);
        assert_eq!(line.trim_end().lines().count(), 1, "{args:?}: {line}");
    }
}
