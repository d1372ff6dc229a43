//! Why validation runs end without a valid grasp: per class, how many runs
//! of the `validate-grasps` protocol contain an exposed object (≥ 95 %
//! visible; a can with a broad face within 60° of up, a bottle with its
//! axis within 30° of horizontal) and how many valid grasps the estimator
//! finds with and without one.
//!
//! For every run with an exposed object but no valid grasp it prints, per
//! exposed object, the region that shows most of it and why the estimator
//! refused that region (size, face coverage, plane or cylinder fit, neck,
//! bin wall, clutter, approach tilt, or not examined), and a tally of the
//! reasons. For the can runs without an exposed can it prints how many cans
//! the scene holds and why none is exposed (all partly covered, or the
//! visible ones tilted 60–75°, 75–85° or standing on an edge). For every
//! scene in which the estimator, run once for any class (as
//! `validate::run` does for the seed's Statement 2), finds no valid grasp,
//! it lists the scene's objects with their visible fraction and tilt.
//!
//! `cargo run --release -p ballista-vision --example exposed_objects -- 1000 [SEED] [-v]`
//!
//! `-v` prints every region overlapping an exposed object, not only the main
//! one; `--only 3,17,42` looks at these scene indices only; `--even` uses the
//! piles of `validate-grasps --mixes even`; `--two-tools` adds the parallel
//! gripper of `validate-grasps --gripper suction-parallel`.

use ballista_vision::grasp::{
    estimate, explain, EstimatorConfig, Explanation, Gripper, RegionOutcome,
};
use ballista_vision::scene::objects::ObjectClass;
use ballista_vision::scene::{Annotation, Sensor, View};
use ballista_vision::validate::{exposed, preset_max_objects, tilt_deg, Mixes, ProtocolPile};
use std::collections::BTreeMap;

fn describe(o: &RegionOutcome) -> String {
    match o {
        RegionOutcome::NotExamined => "not examined".into(),
        RegionOutcome::Refused(r) => match r {
            ballista_vision::grasp::Refusal::FaceSize { long_m, short_m } => format!(
                "{} ({:.1} × {:.1} mm)",
                r.name(),
                long_m * 1e3,
                short_m * 1e3
            ),
            ballista_vision::grasp::Refusal::FaceCoverage { fraction } => {
                format!("{} ({:.1} %)", r.name(), fraction * 100.0)
            }
            ballista_vision::grasp::Refusal::BodyLength { length_m } => {
                format!("{} ({:.1} mm)", r.name(), length_m * 1e3)
            }
            ballista_vision::grasp::Refusal::Neck { more, fewer } => {
                format!("{} ({more}/{fewer})", r.name())
            }
            _ => r.name().into(),
        },
        RegionOutcome::Grasp(g) if g.valid => "valid grasp".into(),
        RegionOutcome::Grasp(g) => format!(
            "approach: {}",
            g.reason.map(|r| r.describe()).unwrap_or("invalid")
        ),
    }
}

/// The reason's category, for the tally.
fn category(o: &RegionOutcome) -> String {
    match o {
        RegionOutcome::NotExamined => "not examined".into(),
        RegionOutcome::Refused(r) => r.name().into(),
        RegionOutcome::Grasp(g) if g.valid => "valid grasp".into(),
        RegionOutcome::Grasp(g) => format!("{:?}", g.reason.unwrap()),
    }
}

/// Regions overlapping object `index`: (segment, pixels of the object in it).
fn overlaps(view: &View, ex: &Explanation, index: usize) -> Vec<(usize, usize)> {
    let mut count: BTreeMap<usize, usize> = BTreeMap::new();
    for p in view.rendering.visible_pixels(index) {
        let l = ex.segmentation.labels[p as usize];
        if l != ballista_vision::grasp::segment::NO_SEGMENT {
            *count.entry(l as usize).or_default() += 1;
        }
    }
    let mut v: Vec<(usize, usize)> = count.into_iter().collect();
    v.sort_by_key(|x| std::cmp::Reverse(x.1));
    v
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let verbose = args.iter().any(|a| a == "-v");
    // `--even`: the piles of `validate-grasps --mixes even`.
    let mixes = if args.iter().any(|a| a == "--even") {
        Mixes::EvenOdds
    } else {
        Mixes::RandomShare
    };
    // `--only 3,17,42`: look at these scene indices only.
    let only: Option<Vec<usize>> = args.iter().position(|a| a == "--only").map(|i| {
        args[i + 1]
            .split(',')
            .map(|s| s.parse().expect("scene index"))
            .collect()
    });
    let nums: Vec<&String> = args
        .iter()
        .enumerate()
        .filter(|(i, a)| !a.starts_with('-') && (*i == 0 || args[i - 1] != "--only"))
        .map(|(_, a)| a)
        .collect();
    let scenes: usize = nums
        .first()
        .map(|s| s.parse().expect("number of scenes"))
        .unwrap_or(1000);
    let seed: u64 = nums.get(1).map(|s| s.parse().expect("seed")).unwrap_or(1);
    let sensor = Sensor::zivid().with_width(960);
    // `--two-tools`: `validate-grasps --gripper suction-parallel`.
    let second_tool = args
        .iter()
        .any(|a| a == "--two-tools")
        .then_some(Gripper::PARALLEL);
    let cfg = EstimatorConfig {
        sigma_at_1m_m: sensor.noise.sigma_at_1m_m,
        second_tool,
        ..EstimatorConfig::default()
    };
    // Per class: runs, valid, runs with an exposed object, valid among those.
    let mut counts = [[0usize; 4]; 2];
    let mut tally: [BTreeMap<String, usize>; 2] = [BTreeMap::new(), BTreeMap::new()];
    // Can runs without an exposed can: category → (runs, valid), and cans per scene.
    let mut hidden: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
    let mut hidden_cans: BTreeMap<usize, usize> = BTreeMap::new();
    // Those without a valid grasp: the outcome of the most visible can's main region.
    let mut hidden_why: BTreeMap<String, usize> = BTreeMap::new();
    // Scenes examined, and those without a valid grasp of any class.
    let (mut examined, mut without_any) = (0usize, 0usize);
    for i in 0..scenes {
        if only.as_ref().is_some_and(|o| !o.contains(&i)) {
            continue;
        }
        let pile = ProtocolPile::generate(i, scenes, seed, &sensor, mixes);
        let (scene, view, up) = (&pile.scene, pile.view(), pile.up_camera);
        let frame = pile.frame(&sensor);
        examined += 1;
        if !estimate(&frame, &cfg, None, 1)
            .first()
            .is_some_and(|g| g.valid)
        {
            without_any += 1;
            let objects: Vec<String> = view
                .annotations
                .iter()
                .map(|a| {
                    format!(
                        "{} {:.0}%/{:.0}°",
                        a.class.name(),
                        a.visible_fraction * 100.0,
                        tilt_deg(a, &up)
                    )
                })
                .collect();
            println!(
                "scene {i}: no valid grasp of any class; objects [visible/tilt]: {}",
                objects.join(", ")
            );
        }
        for (ci, class) in [ObjectClass::Bottle, ObjectClass::Can]
            .into_iter()
            .enumerate()
        {
            if !scene.objects.iter().any(|o| o.class == class) {
                continue;
            }
            let ex = explain(&frame, &cfg, Some(class), 1);
            let valid = ex.grasps.first().is_some_and(|g| g.valid);
            let exposed_objects: Vec<&Annotation> = view
                .annotations
                .iter()
                .filter(|a| a.class == class && exposed(a, &up))
                .collect();
            let is_exposed = !exposed_objects.is_empty();
            let c = &mut counts[ci];
            c[0] += 1;
            c[1] += usize::from(valid);
            c[2] += usize::from(is_exposed);
            c[3] += usize::from(valid && is_exposed);
            if is_exposed && !valid {
                println!(
                    "scene {i} (mix{}, {} objects) {}: {} exposed, no valid grasp",
                    preset_max_objects(i, scenes),
                    scene.objects.len(),
                    class.name(),
                    exposed_objects.len()
                );
                // The run's reason: that of the exposed object whose main
                // region got furthest (a grasp beats a refusal).
                let mut run_reason: Option<(u8, String)> = None;
                for a in &exposed_objects {
                    let ov = overlaps(view, &ex, a.object_index);
                    let visible = a.px_count_visib as usize;
                    let Some(&(seg, n)) = ov.first() else {
                        println!("  object {}: in no region", a.object_index);
                        continue;
                    };
                    let shown = if verbose { ov.len() } else { 1 };
                    for &(seg, n) in ov.iter().take(shown) {
                        let size = ex.segmentation.segments[seg].pixels.len();
                        println!(
                            "  object {} (tilt {:.1}°, {:.0} % visible): region rank {} \
                             holds {:.0} % of it, {:.0} % of the region is it: {}",
                            a.object_index,
                            tilt_deg(a, &up),
                            a.visible_fraction * 100.0,
                            ex.rank[seg],
                            100.0 * n as f64 / visible as f64,
                            100.0 * n as f64 / size as f64,
                            describe(&ex.outcomes[seg])
                        );
                    }
                    let size = ex.segmentation.segments[seg].pixels.len();
                    let o = &ex.outcomes[seg];
                    let mut cat = category(o);
                    if (n as f64) < 0.95 * size as f64 {
                        cat = format!("{cat}, region merged with a neighbour");
                    }
                    let level = match o {
                        RegionOutcome::Grasp(_) => 2,
                        RegionOutcome::Refused(_) => 1,
                        RegionOutcome::NotExamined => 0,
                    };
                    if run_reason.as_ref().is_none_or(|r| level > r.0) {
                        run_reason = Some((level, cat));
                    }
                }
                let reason = run_reason.map_or("no region".into(), |r| r.1);
                *tally[ci].entry(reason).or_default() += 1;
            }
            if class == ObjectClass::Can && !is_exposed {
                let cans: Vec<&Annotation> = view
                    .annotations
                    .iter()
                    .filter(|a| a.class == ObjectClass::Can)
                    .collect();
                *hidden_cans.entry(cans.len()).or_default() += 1;
                // The least tilted of the fully visible cans decides.
                let best = cans
                    .iter()
                    .filter(|a| a.visible_fraction >= 0.95)
                    .map(|a| tilt_deg(a, &up))
                    .fold(f64::INFINITY, f64::min);
                let cat = if best.is_infinite() {
                    "all cans < 95 % visible"
                } else if best <= 75.0 {
                    "a visible can tilted 60-75°"
                } else if best <= 85.0 {
                    "a visible can tilted 75-85°"
                } else {
                    "visible cans on an edge (> 85°)"
                };
                let e = hidden.entry(cat).or_default();
                e.0 += 1;
                e.1 += usize::from(valid);
                let detail: Vec<String> = cans
                    .iter()
                    .map(|a| {
                        format!(
                            "{:.0}%/{:.0}°",
                            a.visible_fraction * 100.0,
                            tilt_deg(a, &up)
                        )
                    })
                    .collect();
                // Why the most visible can gives no grasp: its main region's outcome.
                let why = if valid {
                    String::new()
                } else {
                    cans.iter()
                        .max_by(|a, b| a.visible_fraction.total_cmp(&b.visible_fraction))
                        .and_then(|a| overlaps(view, &ex, a.object_index).first().copied())
                        .map_or("; most visible can in no region".into(), |(seg, _)| {
                            let o = &ex.outcomes[seg];
                            *hidden_why.entry(category(o)).or_default() += 1;
                            format!("; most visible can: {}", describe(o))
                        })
                };
                println!(
                    "scene {i} can, none exposed ({cat}; valid grasp: {valid}{why}): {} cans [visible/tilt: {}]",
                    cans.len(),
                    detail.join(" ")
                );
            }
        }
    }
    println!();
    for (name, c) in ["bottle", "can"].iter().zip(&counts) {
        println!(
            "{name}: {} runs, {} valid; {} with an exposed object ({} valid), {} without ({} valid)",
            c[0],
            c[1],
            c[2],
            c[3],
            c[0] - c[2],
            c[1] - c[3]
        );
    }
    for (name, t) in ["bottle", "can"].iter().zip(&tally) {
        println!("{name} runs with an exposed object and no valid grasp, by reason:");
        for (reason, n) in t {
            println!("  {n:4}  {reason}");
        }
    }
    println!("can runs without an exposed can (runs, valid grasps):");
    for (cat, (n, v)) in &hidden {
        println!("  {n:4} ({v} valid)  {cat}");
    }
    println!("  without a valid grasp, the most visible can's main region:");
    for (why, n) in &hidden_why {
        println!("    {n:4}  {why}");
    }
    println!("  cans per such scene (cans: scenes):");
    for (cans, n) in &hidden_cans {
        println!("    {cans}: {n}");
    }
    println!("any class: {without_any} of {examined} scenes without a valid grasp");
}
