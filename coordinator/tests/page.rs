//! The viewer page's data is the simulator's: a pose per trace line with the line itself; at
//! every pose the standing feet's contact forces hold the robot's weight, the support polygon is
//! the hull of the standing feet with the centre of mass as far inside it as the trace says, and
//! the torque ratios are the trace's largest (a swing line's figures: the worst of its swing); the page inlines everything and names no other
//! file or address.

use selfplan_coordinator::formats::trace::trace_plan;
use selfplan_coordinator::page::{page_html, scene_of};
use selfplan_coordinator::{Scenario, build_sim, read_plan};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace")
        .to_path_buf()
}

/// Signed distance of (x, y) inside the counter-clockwise polygon `hull` (negative outside).
fn inside(hull: &[[f64; 3]], x: f64, y: f64) -> f64 {
    let mut d = f64::INFINITY;
    for k in 0..hull.len() {
        let (a, b) = (hull[k], hull[(k + 1) % hull.len()]);
        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
        let len = ex.hypot(ey);
        d = d.min((ex * (y - a[1]) - ey * (x - a[0])) / len);
    }
    d
}

/// Whether a pose's figure agrees with its trace line's, `slack` being how much better the
/// pose's is: equal within `tol`, or on a `swing` line (whose figures are the worst of its swing,
/// its pose the last) no worse.
fn agrees(phase: &str, slack: f64, tol: f64) -> bool {
    if phase == "swing" {
        slack >= -tol
    } else {
        slack.abs() < tol
    }
}

#[test]
fn every_pose_is_the_trace_line_and_its_forces_hold_the_robot() {
    for stem in ["step-5in", "boulder", "dem"] {
        let sc = Scenario::load(&root().join(format!("scenarios/{stem}.toml"))).expect(stem);
        let plan = read_plan(&root().join(format!("plans/{stem}.json")), sc.inventory())
            .expect("plan")
            .ids;
        let sim = build_sim(&sc).expect("sim");
        let (lines, e) = trace_plan(&sim, &plan);
        let scene = scene_of(&sim, sc.inventory(), &plan, &sc.name, "test");
        assert_eq!(scene.poses.len(), lines.len(), "{stem}");
        assert_eq!(scene.executed, e.executed, "{stem}");
        assert_eq!(scene.plan.len(), plan.len(), "{stem}");
        assert_eq!(scene.stop.kind, if e.reached { "reached" } else { "end" });
        let (_, mass) = sim.centre_of_mass(sim.start());
        let weight = mass * sim.config().gravity;
        // A foot's contact point lies within its sphere's radius of the sphere's centre line.
        let r = sim.robot().limb_model.radius;
        for (n, (p, l)) in scene.poses.iter().zip(&lines).enumerate() {
            assert_eq!(&p.line, l, "{stem} pose {n}");
            let standing: Vec<_> = l.feet.iter().filter(|f| f.contact).collect();
            let pushes: Vec<_> = p.limbs.iter().filter_map(|d| d.force).collect();
            assert_eq!(
                pushes.len(),
                standing.len(),
                "{stem} pose {n}: a force per standing foot"
            );
            // Quasi-static: the terrain's forces carry the weight and nothing pushes sideways
            // on the whole.
            let sum = pushes
                .iter()
                .fold([0.0; 3], |s, f| [s[0] + f[0], s[1] + f[1], s[2] + f[2]]);
            assert!(
                (sum[2] - weight).abs() < 1e-3 * weight,
                "{stem} pose {n}: {sum:?} vs {weight}"
            );
            assert!(
                sum[0].abs().max(sum[1].abs()) < 1e-3 * weight,
                "{stem} pose {n}: {sum:?}"
            );
            // The support polygon: the standing feet's contact points, the centre of mass inside by
            // the trace's margin.
            if p.support.len() >= 3 {
                for c in &p.support {
                    assert!(
                        standing
                            .iter()
                            .any(|f| (f.x - c[0]).hypot(f.y - c[1]) <= r + 1e-6),
                        "{stem} pose {n}: a corner {c:?} that is no standing foot"
                    );
                }
                // A swing line's figures are the worst over the swing, its pose the last.
                let m = inside(&p.support, p.com[0], p.com[1]);
                let ok = agrees(l.phase, m - l.com_margin_m, 1e-5);
                assert!(
                    ok,
                    "{stem} pose {n} ({}): {m} vs {}",
                    l.phase, l.com_margin_m
                );
            }
            let worst = p.limbs.iter().flat_map(|d| d.ratio).fold(0.0, f64::max);
            let ok = agrees(l.phase, l.max_torque_ratio - worst, 2e-4);
            assert!(
                ok,
                "{stem} pose {n} ({}): {worst} vs {}",
                l.phase, l.max_torque_ratio
            );
        }
    }
}

#[test]
fn the_page_inlines_everything_and_no_name_can_close_its_script() {
    let sc = Scenario::load(&root().join("scenarios/step-5in.toml")).expect("scenario");
    let plan = read_plan(&root().join("plans/step-5in.json"), sc.inventory())
        .expect("plan")
        .ids;
    let sim = build_sim(&sc).expect("sim");
    let scene = scene_of(
        &sim,
        sc.inventory(),
        &plan,
        "</script><script>alert(1)</script>",
        "x",
    );
    let html = page_html(&scene);
    assert_eq!(
        html.matches("</script>").count(),
        3,
        "the scene's, three.js's and ours"
    );
    assert!(
        !html.contains("<script>alert"),
        "a name closed the scene's element"
    );
    assert!(html.contains("&lt;/script&gt;"), "the title is escaped");
    for attr in ["src=\"http", "href=\"http", "src='http", "href='http", "@@"] {
        assert!(!html.contains(attr), "the page has {attr}");
    }
    // The scene's JSON reads back whole.
    let start = html.find("id=\"scene-data\">").expect("scene") + "id=\"scene-data\">".len();
    let end = start + html[start..].find("</script>").expect("end");
    let v: serde_json::Value = serde_json::from_str(&html[start..end]).expect("JSON");
    assert_eq!(v["scenario"], "</script><script>alert(1)</script>");
    assert_eq!(v["poses"].as_array().map(Vec::len), Some(scene.poses.len()));
}
