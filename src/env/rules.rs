//! How many powerlines and substations one action may affect: grid2op's `DefaultRules` (at most
//! `MAX_LINE_STATUS_CHANGED` lines and `MAX_SUB_CHANGED` substations in the whole grid) or its
//! `RulesByArea` (those maxima in each area instead: an area is a set of substations, and a line
//! belongs to the area of its origin substation, as `RulesByArea.initialize` assigns them).
//! Cooldowns and reconnections are checked by the step itself, as both rule classes share them.

use super::environment::Parameters;

#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum GameRules {
    /// `DefaultRules`: the maxima apply to the whole grid.
    #[default]
    WholeGrid,
    /// `RulesByArea`: the maxima apply per area.
    ByArea {
        /// Area of each substation.
        sub_area: Vec<usize>,
        /// Area of each powerline (its origin substation's).
        line_area: Vec<usize>,
        areas: usize,
    },
}

impl GameRules {
    /// `RulesByArea(areas)` on a grid of `n_sub` substations whose lines start at `line_or_sub`.
    /// As grid2op's `initialize`, every substation must be in exactly one area.
    pub fn by_area(
        areas: &[Vec<usize>],
        n_sub: usize,
        line_or_sub: &[usize],
    ) -> Result<GameRules, String> {
        let mut sub_area = vec![usize::MAX; n_sub];
        for (a, subs) in areas.iter().enumerate() {
            for &s in subs {
                let Some(slot) = sub_area.get_mut(s) else {
                    return Err(format!(
                        "area {a} lists substation {s}, the grid has {n_sub} substations"
                    ));
                };
                if *slot != usize::MAX && *slot != a {
                    return Err(format!("substation {s} is in areas {} and {a}", *slot));
                }
                *slot = a;
            }
        }
        if let Some(s) = sub_area.iter().position(|&a| a == usize::MAX) {
            return Err(format!("substation {s} is in no area"));
        }
        let line_area = line_or_sub
            .iter()
            .map(|&s| {
                sub_area
                    .get(s)
                    .copied()
                    .ok_or(format!("line origin substation {s}"))
            })
            .collect::<Result<_, _>>()?;
        Ok(GameRules::ByArea {
            sub_area,
            line_area,
            areas: areas.len(),
        })
    }

    /// Why an action affecting `lines` and `subs` breaks these rules under `p`, if it does
    /// (line statuses checked before substations, as grid2op does).
    pub fn too_many(&self, lines: &[usize], subs: &[usize], p: &Parameters) -> Option<String> {
        match self {
            GameRules::WholeGrid => {
                if lines.len() > p.max_line_status_changed {
                    Some(format!(
                        "{} lines affected (max {})",
                        lines.len(),
                        p.max_line_status_changed
                    ))
                } else if subs.len() > p.max_sub_changed {
                    Some(format!(
                        "{} substations affected (max {})",
                        subs.len(),
                        p.max_sub_changed
                    ))
                } else {
                    None
                }
            }
            GameRules::ByArea {
                sub_area,
                line_area,
                areas,
            } => {
                let over = |items: &[usize], area_of: &[usize], max: usize| {
                    (0..*areas)
                        .map(|a| (a, items.iter().filter(|&&i| area_of[i] == a).count()))
                        .find(|&(_, n)| n > max)
                };
                if let Some((a, n)) = over(lines, line_area, p.max_line_status_changed) {
                    Some(format!(
                        "{n} lines affected in area {a} (max {} per area)",
                        p.max_line_status_changed
                    ))
                } else {
                    over(subs, sub_area, p.max_sub_changed).map(|(a, n)| {
                        format!(
                            "{n} substations affected in area {a} (max {} per area)",
                            p.max_sub_changed
                        )
                    })
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_areas() -> GameRules {
        // Substations 0, 1 | 2, 3; lines 0: 0→2, 1: 2→3, 2: 1→0.
        GameRules::by_area(&[vec![1, 0], vec![3, 2]], 4, &[0, 2, 1]).expect("valid areas")
    }

    #[test]
    fn one_change_per_area_is_legal_where_the_whole_grid_allows_one() {
        let p = Parameters::default();
        let rules = two_areas();
        assert_eq!(rules.too_many(&[0, 1], &[], &p), None);
        assert_eq!(rules.too_many(&[], &[0, 3], &p), None);
        assert!(GameRules::WholeGrid.too_many(&[0, 1], &[], &p).is_some());
        let two_in_area_0 = rules.too_many(&[0, 2], &[], &p).expect("illegal");
        assert!(two_in_area_0.contains("area 0"), "{two_in_area_0}");
        let subs = rules.too_many(&[], &[2, 3], &p).expect("illegal");
        assert!(
            subs.contains("substations") && subs.contains("area 1"),
            "{subs}"
        );
    }

    #[test]
    fn areas_must_cover_every_substation_once() {
        let missing = GameRules::by_area(&[vec![0, 1], vec![2]], 4, &[]).expect_err("missing");
        assert!(missing.contains("substation 3"), "{missing}");
        let twice = GameRules::by_area(&[vec![0, 1], vec![1, 2, 3]], 4, &[]).expect_err("twice");
        assert!(twice.contains("substation 1"), "{twice}");
        let outside = GameRules::by_area(&[vec![0, 1, 2, 3, 9]], 4, &[]).expect_err("outside");
        assert!(outside.contains("substation 9"), "{outside}");
    }
}
