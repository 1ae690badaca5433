//! Attack exposure of a grid state: the attackable lines whose loss alone would cut an energised
//! bus (one that holds a load, a generator, a shunt or a line end) off the rest of the grid. In grid2op (and in `env`) that is a game
//! over ("non connected grid"), so one line attack on such a bridge ends the episode whatever the
//! agent does next; the guard prefers states with fewer of them.

use crate::env::Observation;
use crate::env::layout::TopoLayout;
use crate::grid::Network;

/// Busbars per substation (grid2op's `n_busbar_per_sub`; topo_vect holds 1 or 2).
const BUSBARS: usize = 2;

/// Reusable scratch for the connectivity checks (no allocation per call once warm).
#[derive(Clone, Debug, Default)]
pub struct ExposureCheck {
    parent: Vec<usize>,
    element_nodes: Vec<usize>,
    /// Shunts are not in topo_vect: they stay on busbar 1 of their substation (as in the env).
    shunt_nodes: Vec<usize>,
}

impl ExposureCheck {
    pub fn new(net: &Network) -> ExposureCheck {
        ExposureCheck {
            shunt_nodes: net
                .shunts
                .iter()
                .filter(|s| s.in_service)
                .map(|s| s.sub)
                .collect(),
            ..ExposureCheck::default()
        }
    }

    fn find(parent: &mut [usize], mut x: usize) -> usize {
        while parent[x] != x {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        x
    }

    /// Bus node of topology position `pos` (None: disconnected): substation s, busbar b → s + (b − 1)·n_sub.
    fn node(layout: &TopoLayout, obs: &Observation, pos: usize) -> Option<usize> {
        match obs.topo_vect.get(pos).copied() {
            Some(b) if b >= 1 => Some(layout.sub_of_pos[pos] + (b as usize - 1) * layout.n_sub),
            _ => None,
        }
    }

    /// How many of the connected `attackable` lines are exposed in `obs`.
    pub fn count(&mut self, layout: &TopoLayout, obs: &Observation, attackable: &[usize]) -> u32 {
        let n_nodes = BUSBARS * layout.n_sub;
        self.element_nodes.clear();
        for &pos in layout.load_pos.iter().chain(layout.gen_pos.iter()) {
            if let Some(n) = Self::node(layout, obs, pos)
                && n < n_nodes
            {
                self.element_nodes.push(n);
            }
        }
        self.element_nodes
            .extend(self.shunt_nodes.iter().filter(|&&n| n < n_nodes));
        let base_elements = self.element_nodes.len();
        let mut exposed = 0;
        for &cut in attackable {
            if !obs.line_status.get(cut).copied().unwrap_or(false) {
                continue;
            }
            self.parent.clear();
            self.parent.extend(0..n_nodes);
            self.element_nodes.truncate(base_elements);
            for l in 0..layout.n_line {
                if l == cut || !obs.line_status.get(l).copied().unwrap_or(false) {
                    continue;
                }
                let (Some(a), Some(b)) = (
                    Self::node(layout, obs, layout.line_or_pos[l]),
                    Self::node(layout, obs, layout.line_ex_pos[l]),
                ) else {
                    continue;
                };
                if a >= n_nodes || b >= n_nodes {
                    continue;
                }
                // A bus that only line ends energise must stay connected too (spec §3.6).
                self.element_nodes.extend([a, b]);
                let (ra, rb) = (
                    Self::find(&mut self.parent, a),
                    Self::find(&mut self.parent, b),
                );
                self.parent[ra] = rb;
            }
            let Some(&first) = self.element_nodes.first() else {
                continue;
            };
            let root = Self::find(&mut self.parent, first);
            if self
                .element_nodes
                .iter()
                .any(|&n| Self::find(&mut self.parent, n) != root)
            {
                exposed += 1;
            }
        }
        exposed
    }
}
