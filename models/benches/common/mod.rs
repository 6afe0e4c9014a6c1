//! What the benchmarks share: the recorded sonar input of a run through the `paper` world.

use models::config::Config;
use models::geom::Pose;
use models::navigator::{NavInputs, Navigator};
use models::plant::world::World;
use models::plant::Plant;
use models::sim::plant_for;

/// Poses and sonar ranges of the first 900 control steps (50 Hz) of the default navigator
/// driving the plant through `world`.
pub fn record_frames(world: &World) -> Vec<(Pose, Vec<f64>)> {
    let cfg = Config::default();
    let mut plant = Plant::in_world(plant_for(&cfg), world).unwrap();
    let mut nav = Navigator::new(cfg).unwrap();
    let mut out = Vec::new();
    for _ in 0..900 {
        let ranges = plant.sonar_ranges().to_vec();
        let pose = plant.true_pose();
        let o = nav.step(
            &NavInputs {
                pose,
                goal: Some(world.goal),
                ranges: &ranges,
            },
            0.02,
        );
        plant.step(o.left, o.right, 0.02).unwrap();
        out.push((pose, ranges));
    }
    out
}
