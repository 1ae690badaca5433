//! grid2op's `topo_vect` layout: every element end has one position, substations in order, and
//! inside a substation line origins/extremities by line id, then generators, then loads, then
//! storage units (`Network::sub_elements`). Also the grid2op names of elements used by action
//! dicts.

use crate::grid::{Network, SubElement};

#[derive(Clone, Debug, PartialEq)]
pub struct TopoLayout {
    pub n_sub: usize,
    pub n_line: usize,
    pub n_gen: usize,
    pub n_load: usize,
    pub dim_topo: usize,
    /// Elements per substation (grid2op `sub_info`).
    pub sub_info: Vec<usize>,
    /// First topo_vect position of each substation.
    pub sub_start: Vec<usize>,
    pub line_or_pos: Vec<usize>,
    pub line_ex_pos: Vec<usize>,
    pub gen_pos: Vec<usize>,
    pub load_pos: Vec<usize>,
    pub storage_pos: Vec<usize>,
    /// What sits at each position, and its substation.
    pub element_at: Vec<SubElement>,
    pub sub_of_pos: Vec<usize>,
}

impl TopoLayout {
    pub fn new(net: &Network) -> TopoLayout {
        let n_sub = net.n_sub();
        let mut layout = TopoLayout {
            n_sub,
            n_line: net.branches.len(),
            n_gen: net.gens.len(),
            n_load: net.loads.len(),
            dim_topo: 0,
            sub_info: Vec::with_capacity(n_sub),
            sub_start: Vec::with_capacity(n_sub),
            line_or_pos: vec![0; net.branches.len()],
            line_ex_pos: vec![0; net.branches.len()],
            gen_pos: vec![0; net.gens.len()],
            load_pos: vec![0; net.loads.len()],
            storage_pos: vec![0; net.storages.len()],
            element_at: Vec::new(),
            sub_of_pos: Vec::new(),
        };
        for s in 0..n_sub {
            let elements = net.sub_elements(s);
            layout.sub_start.push(layout.element_at.len());
            layout.sub_info.push(elements.len());
            for el in elements {
                let pos = layout.element_at.len();
                match el {
                    SubElement::BranchOr(i) => layout.line_or_pos[i] = pos,
                    SubElement::BranchEx(i) => layout.line_ex_pos[i] = pos,
                    SubElement::Gen(i) => layout.gen_pos[i] = pos,
                    SubElement::Load(i) => layout.load_pos[i] = pos,
                    SubElement::Storage(i) => layout.storage_pos[i] = pos,
                }
                layout.element_at.push(el);
                layout.sub_of_pos.push(s);
            }
        }
        layout.dim_topo = layout.element_at.len();
        layout
    }

    /// Positions of substation `sub`.
    pub fn sub_positions(&self, sub: usize) -> std::ops::Range<usize> {
        self.sub_start[sub]..self.sub_start[sub] + self.sub_info[sub]
    }
}
