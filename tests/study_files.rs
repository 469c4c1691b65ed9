//! Every shipped study file (`scenarios/study-*.toml`) resolves from a clean
//! clone: its base is found, every point validates, the grid has the
//! product of the sweeps' lengths, a paired sweep sharing its axis (a
//! cycle 2n - 1 points per chain: down, then up without repeating the
//! lowest) and every point has its own key.

use usm::study::Study;

#[test]
fn shipped_study_files_resolve() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("study-") && n.ends_with(".toml"))
        })
        .collect();
    files.sort();
    assert!(files.len() >= 12, "{files:?}");
    for f in &files {
        let s = Study::from_file(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        // A paired sweep shares the axis of the one before it.
        let n: usize = s
            .sweeps
            .iter()
            .filter(|w| !w.paired)
            .map(|w| w.values.len())
            .product();
        // A cycle: one chain per combination of the other sweeps, each
        // 2m - 1 points for the m values of the cycle's sweep.
        let expected = match s.protocol.cycle_parameter() {
            Some(c) => {
                let m = s
                    .sweeps
                    .iter()
                    .find(|w| w.parameter == c)
                    .unwrap()
                    .values
                    .len();
                assert_eq!(s.chains.len(), n / m, "{}", f.display());
                n / m * (2 * m - 1)
            }
            None => n,
        };
        assert_eq!(s.points.len(), expected, "{}", f.display());
        let mut keys: Vec<&str> = s.points.iter().map(|p| p.key.as_str()).collect();
        keys.sort();
        keys.dedup();
        assert_eq!(keys.len(), s.points.len(), "{}: keys repeat", f.display());
    }
}

/// `simulation.layer_points_per_wave` sets the transient's layer points
/// (per wavelength over the model) and is refused below 8, naming the key.
#[test]
fn layer_points_per_wave_reaches_the_run_options() {
    let mut sc = usm::scenario::Scenario::preset("usr60").unwrap();
    let default = usm::sim::RunOptions::from_model(&usm::model::Model::build(&sc).unwrap());
    assert_eq!(default.layer_points, 64 * 3);
    sc.simulation.layer_points_per_wave = Some(128);
    let model = usm::model::Model::build(&sc).unwrap();
    assert_eq!(
        usm::sim::RunOptions::from_model(&model).layer_points,
        128 * 3
    );
    sc.simulation.layer_points_per_wave = Some(4);
    let e = sc.validate().unwrap_err().to_string();
    assert!(
        e.contains("simulation.layer_points_per_wave") && e.contains(">= 8"),
        "{e}"
    );
}
