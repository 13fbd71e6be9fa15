//! Cases: campaign expansion, stable names, and partitions that are disjoint and cover all.

use std::collections::BTreeSet;
use std::path::Path;
use std::sync::Arc;

use proptest::prelude::*;
use rotorhil_bench::cases::{expand, Case, Partition};
use rotorhil_bench::scenario::Scenario;

fn scenario(name: &str, campaign: &str) -> Arc<Scenario> {
    Arc::new(
        Scenario::parse(
            &format!("name = \"{name}\"\nduration_s = 1.0\n{campaign}"),
            Path::new("s.toml"),
        )
        .unwrap(),
    )
}

const GRID: &str = "[campaign]\nkind = \"grid\"\n[[campaign.parameter]]\nkey = \"bearing.bushing.kxx_n_per_m\"\npercent = [-20, 0, 20]\n[[campaign.parameter]]\nkey = \"input_delay_steps\"\nvalues = [1, 2]\n";

#[test]
fn a_grid_gives_every_combination_named_by_its_parameters() {
    let cases = expand(&[scenario("lev", GRID)]).unwrap();
    let names: Vec<&str> = cases.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(cases.len(), 7);
    assert!(names.contains(&"lev"));
    assert!(
        names.contains(&"lev[bearing.bushing.kxx_n_per_m=+20%,input_delay_steps=2]"),
        "{names:?}"
    );
    assert!(names.contains(&"lev[bearing.bushing.kxx_n_per_m=-20%,input_delay_steps=1]"));
}

#[test]
fn random_draws_are_seeded_and_within_their_spread() {
    let text = "[campaign]\nkind = \"random\"\ndraws = 50\nseed = 7\n[[campaign.parameter]]\nkey = \"sensor.amb_x|amb_y.gain\"\nspread_percent = 5\n";
    let a = expand(&[scenario("r", text)]).unwrap();
    let b = expand(&[scenario("r", text)]).unwrap();
    assert_eq!(
        a.iter().map(|c| &c.name).collect::<Vec<_>>(),
        b.iter().map(|c| &c.name).collect::<Vec<_>>()
    );
    let values: Vec<f64> = a
        .iter()
        .skip(1)
        .flat_map(|c| c.variant_values())
        .map(|(_, v)| v)
        .collect();
    assert_eq!(values.len(), 50);
    assert!(values.iter().all(|v| v.abs() <= 5.0));
    // The draws use the spread, not a corner of it.
    assert!(
        values.iter().any(|v| *v > 3.0) && values.iter().any(|v| *v < -3.0),
        "{values:?}"
    );
}

#[test]
fn two_scenarios_of_one_name_are_refused() {
    let e = expand(&[scenario("a", ""), scenario("a", "")]).unwrap_err();
    assert!(e.to_string().contains("`a`"), "{e}");
}

#[test]
fn partition_parses_i_of_n_and_the_job_index() {
    assert_eq!(
        Partition::parse("1/3", None),
        Ok(Partition { index: 1, count: 3 })
    );
    assert_eq!(
        Partition::parse("3", Some("2")),
        Ok(Partition { index: 2, count: 3 })
    );
    assert!(Partition::parse("3/3", None).is_err());
    assert!(Partition::parse("0/0", None).is_err());
    assert!(Partition::parse("3", None)
        .unwrap_err()
        .contains("JOB_COMPLETION_INDEX"));
    assert!(Partition::parse("a/2", None).is_err());
}

fn many_cases(n: usize) -> Vec<Case> {
    let s: Vec<_> = (0..n).map(|i| scenario(&format!("s{i:03}"), "")).collect();
    expand(&s).unwrap()
}

proptest! {
    #[test]
    fn shares_are_disjoint_and_cover_every_case(n in 0usize..40, count in 1usize..9) {
        let all: BTreeSet<String> = many_cases(n).into_iter().map(|c| c.name).collect();
        let mut seen = BTreeSet::new();
        let mut sizes = vec![];
        for index in 0..count {
            let share = Partition { index, count }.select(many_cases(n));
            sizes.push(share.len());
            for c in share {
                prop_assert!(seen.insert(c.name), "a case in two shares");
            }
        }
        prop_assert_eq!(seen, all);
        // Balanced: shares differ by at most one case.
        prop_assert!(sizes.iter().max().unwrap() - sizes.iter().min().unwrap() <= 1);
    }
}
