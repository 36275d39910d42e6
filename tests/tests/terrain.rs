//! The terrain a rover meets, as a user drives it: the shipped maps are what `selfplan terrain`
//! writes for their seeds; every new scenario's seed-1 plan verifies to its goal with the trace
//! saying so; a map given inline plans; bad maps and goals exit 2 naming the file and the key.

use selfplan_e2e::{binary, root, run, scratch};
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(300);

#[test]
fn the_shipped_maps_are_the_generators_for_seed_1() {
    let dir = scratch("terrain-maps");
    for world in ["rocks", "dem"] {
        let out = dir.join(format!("{world}.asc"));
        let r = run(
            &binary("selfplan"),
            &[
                "terrain",
                world,
                "--seed",
                "1",
                "--out",
                out.to_str().expect("path"),
            ],
            &root(),
            LIMIT,
        );
        assert_eq!(r.code, Some(0), "{}", r.stderr);
        let made = std::fs::read(&out).expect("written");
        let shipped = std::fs::read(root().join(format!("maps/{world}.asc"))).expect("shipped");
        assert!(
            made == shipped,
            "maps/{world}.asc is not `selfplan terrain {world} --seed 1`"
        );
        let other = dir.join("other.asc");
        run(
            &binary("selfplan"),
            &[
                "terrain",
                world,
                "--seed",
                "2",
                "--out",
                other.to_str().expect("path"),
            ],
            &root(),
            LIMIT,
        );
        assert_ne!(
            std::fs::read(&other).expect("written"),
            shipped,
            "seed 2 differs"
        );
    }
}

#[test]
fn every_new_scenario_plan_reaches_its_goal() {
    let dir = scratch("terrain-verify");
    for n in [
        "block",
        "gap",
        "slope-15deg",
        "chimney",
        "boulder",
        "rocks",
        "dem",
    ] {
        let trace = dir.join(format!("{n}.jsonl"));
        let r = run(
            &binary("selfplan"),
            &[
                "verify",
                &format!("scenarios/{n}.toml"),
                &format!("plans/{n}.json"),
                "--trace",
                trace.to_str().expect("path"),
            ],
            &root(),
            LIMIT,
        );
        assert_eq!(r.code, Some(0), "{n}: {}{}", r.stdout, r.stderr);
        assert!(r.stdout.contains("reached true"), "{n}: {}", r.stdout);
        let lines = selfplan_e2e::read_jsonl(&trace);
        assert_eq!(lines.last().expect("a trace")["stop"], "reached", "{n}");
    }
}

#[test]
fn an_inline_map_plans_and_bad_maps_and_goals_exit_2_naming_them() {
    let dir = scratch("terrain-bad");
    let row = vec!["0.0"; 120].join(", ");
    let rows = vec![format!("[{row}]"); 50].join(",\n  ");
    let inline = selfplan_e2e::scenario(&dir, |s| {
        s.replace("goal_x = 0.6096            # 24 in", "goal_x = 0.1")
            + &format!(
                "\n[terrain.map]\ncell = 0.02\norigin = [-0.6, -0.5]\nrows = [\n  {rows}\n]\n"
            )
    });
    let out = dir.join("p.json");
    let r = run(
        &binary("selfplan"),
        &[
            "plan",
            inline.to_str().expect("path"),
            "--seed",
            "1",
            "--quiet",
            "--in-process",
            "--out",
            out.to_str().expect("path"),
        ],
        &root(),
        LIMIT,
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let cases: [(&str, &str, &str); 4] = [
        ("[terrain.map]\nfile = \"missing.asc\"\n", "", "missing.asc"),
        (
            "[terrain.map]\nfile = \"bad.asc\"\n",
            "ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 0.1\n1 2 3\n4 5\n",
            "bad.asc: line 7",
        ),
        (
            "[[terrain.box]]\ncenter = [0.5, 0.0, 0.05]\nsize = [0.2, -0.4, 0.1]\n",
            "",
            "terrain.box[0].size[1]",
        ),
        ("[terrain.map]\ncell = 0.1\n", "", "terrain.map"),
    ];
    for (k, (table, file, said)) in cases.iter().enumerate() {
        let sub = dir.join(format!("case{k}"));
        std::fs::create_dir_all(&sub).expect("dir");
        if !file.is_empty() {
            std::fs::write(sub.join("bad.asc"), file).expect("write");
        }
        let sc = selfplan_e2e::scenario(&sub, |s| s + "\n" + table);
        let r = run(
            &binary("selfplan"),
            &["filters", sc.to_str().expect("path")],
            &root(),
            LIMIT,
        );
        assert_eq!(r.code, Some(2), "case {k}: {}", r.stderr);
        assert!(r.stderr.contains(said), "case {k}: {}", r.stderr);
    }
    let both = selfplan_e2e::scenario(&dir, |s| {
        s.replace(
            "needs = [",
            "goal = { x = 0.5, y = 0.0, radius = 0.2 }\nneeds = [",
        )
    });
    let r = run(
        &binary("selfplan"),
        &["filters", both.to_str().expect("path")],
        &root(),
        LIMIT,
    );
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(r.stderr.contains("task.goal_x"), "{}", r.stderr);
}
