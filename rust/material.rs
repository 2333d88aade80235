//! Materials: the discussion's second scene, "some of the original 50 triangles \[with\]
//! different properties, represented by different values of a and m in equation (1)" (mélange
//! rocks, plate-collision debris). A scene gives each initial triangle its own `m`, `a` and
//! `σ0`; its descendants inherit them. The distinct parameter sets are kept once, here, and
//! each element carries the index of its set in one byte of its record (the byte that was
//! padding, [`crate::tree::Tree::material`]): a scene of one material costs nothing more than
//! the paper's.

use crate::error::{Error, Result};
use crate::tree::Tree;
use crate::weibull::Weibull;

/// Most distinct materials in one sample: the index is one byte of the element's record.
pub const MAX_MATERIALS: usize = 256;

/// The distinct Weibull parameter sets of a sample, indexed by the byte each element carries.
#[derive(Debug, Clone, PartialEq)]
pub struct Materials {
    list: Vec<Weibull>,
}

impl Materials {
    /// One material for every triangle (the paper's scene).
    pub fn uniform(weibull: Weibull) -> Materials {
        Materials {
            list: vec![weibull],
        }
    }

    /// From parameter sets and the set of each initial triangle (`map[p]` for position `p`,
    /// in the order of [`Tree::leaves`] on the new grid): the distinct sets in order of first
    /// appearance in the map, and each position's index among them. Sets that are equal, or
    /// unused, are merged or left out, so a uniform map gives one material and indices all
    /// 0, and the run is the one a scalar gives, bit for bit. Each set is checked as
    /// [`Weibull::new`] checks the scalars, the first position using it named.
    pub fn from_sets(sets: &[[f64; 3]], map: &[u8]) -> Result<(Materials, Vec<u8>)> {
        if sets.is_empty() || sets.len() > MAX_MATERIALS {
            return Err(Error::parameter(
                "m, a, sigma0",
                format!("1 to {MAX_MATERIALS} distinct (m, a, sigma0) sets"),
                sets.len(),
            ));
        }
        let mut list: Vec<Weibull> = Vec::new();
        // canonical index of each given set, once met
        let mut canonical = [u8::MAX; MAX_MATERIALS];
        let mut seen = [false; MAX_MATERIALS];
        let mut out = Vec::new();
        crate::error::try_grow(&mut out, map.len())?;
        for (k, &given) in map.iter().enumerate() {
            let g = usize::from(given);
            let Some(&[m, a, sigma0]) = sets.get(g) else {
                return Err(Error::parameter(
                    "material_map",
                    format!("indices of the {} sets", sets.len()),
                    format!("{given} (initial triangle {k})"),
                ));
            };
            if !seen[g] {
                seen[g] = true;
                let w = Weibull::new(m, a, sigma0).map_err(|e| at_position(e, k))?;
                // Compared by bits, so that two sets are one material exactly when eq. (1)
                // is the same function for both (`-0.0` and `0.0` of `a` give the same term).
                let same = |x: &Weibull| {
                    x.m.to_bits() == w.m.to_bits()
                        && (x.a == w.a)
                        && x.sigma0.to_bits() == w.sigma0.to_bits()
                };
                canonical[g] = match list.iter().position(same) {
                    Some(i) => i as u8,
                    None => {
                        list.push(w);
                        (list.len() - 1) as u8
                    }
                };
            }
            out.push(canonical[g]);
        }
        if list.is_empty() {
            return Err(Error::parameter(
                "m, a, sigma0",
                "one value per initial triangle",
                "none",
            ));
        }
        Ok((Materials { list }, out))
    }

    /// Rebuild from saved sets (checked like new ones).
    /// Eq. (1) for grains of `dimension` 2 or 3 in every material ([`Weibull::in_dimension`]).
    pub fn in_dimension(mut self, dimension: u8) -> Materials {
        for w in &mut self.list {
            *w = w.in_dimension(dimension);
        }
        self
    }

    pub fn from_list(list: &[Weibull]) -> Result<Materials> {
        if list.is_empty() || list.len() > MAX_MATERIALS {
            return Err(Error::state(
                "materials",
                format!("{} materials (1 to {MAX_MATERIALS})", list.len()),
            ));
        }
        for w in list {
            Weibull::new(w.m, w.a, w.sigma0)?;
        }
        Ok(Materials {
            list: list.to_vec(),
        })
    }

    /// Material `k`. Every index a tree carries was checked against the list when the tree
    /// was given its materials, so this does not fail.
    #[inline]
    pub fn get(&self, k: u8) -> &Weibull {
        &self.list[k as usize]
    }

    /// The material of element `t`.
    #[inline]
    pub fn of(&self, tree: &Tree, t: u32) -> &Weibull {
        self.get(tree.material(t))
    }

    pub fn list(&self) -> &[Weibull] {
        &self.list
    }

    pub fn len(&self) -> usize {
        self.list.len()
    }

    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// One material: the paper's scene, and what the state saves as scalars alone.
    pub fn is_uniform(&self) -> bool {
        self.list.len() == 1
    }

    /// Whether eq. (1) reads co-ordination numbers for some triangle (a ≠ 0 in some
    /// material): otherwise the run keeps none and skips the search.
    pub fn keeps_coordination(&self) -> bool {
        self.list.iter().any(|w| w.a != 0.0)
    }

    /// The first stress of a compression: where the weakest of the initial triangles
    /// (`d = d0`, `C = 3`) survives with probability `ps`, i.e. the least `σ0 (ln(1/ps))^(1/m)`
    /// over the materials of the initial triangles in the sample (`present`, the indices
    /// used; voids break at no stress and do not count).
    pub fn initial_stress(&self, ps: f64, present: &[bool]) -> Result<f64> {
        let mut first: Option<f64> = None;
        for (w, _) in self.list.iter().zip(present).filter(|(_, &p)| p) {
            let s = w.initial_stress(ps)?;
            first = Some(first.map_or(s, |f: f64| f.min(s)));
        }
        match first {
            Some(s) => Ok(s),
            // (no initial triangle in the sample: every one a void, which a scene refuses)
            None => self.list[0].initial_stress(ps),
        }
    }
}

/// A parameter error of the set at position `k`, which names the position.
fn at_position(e: Error, k: usize) -> Error {
    match e {
        Error::InvalidParameter { name, allowed, got } => Error::InvalidParameter {
            name,
            allowed,
            got: format!("{got} (initial triangle {k})"),
        },
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_sequences_are_one_material() {
        let (m, map) =
            Materials::from_sets(&[[5.0, 4.0, 1.0], [5.0, 4.0, 1.0]], &[0, 1, 1, 0]).unwrap();
        assert_eq!(m, Materials::uniform(Weibull::new(5.0, 4.0, 1.0).unwrap()));
        assert!(map.iter().all(|&k| k == 0));
    }

    #[test]
    fn distinct_sets_in_order_of_first_appearance() {
        // sets given in another order, one unused: canonical order of first appearance
        let sets = [[7.0, 1.0, 1.0], [5.0, 4.0, 1.0], [10.0, 1.0, 1.0]];
        let (m, map) = Materials::from_sets(&sets, &[2, 1, 2]).unwrap();
        assert_eq!(map, vec![0, 1, 0]);
        assert_eq!(m.len(), 2);
        assert_eq!(m.get(1).m, 5.0);
        assert!(m.keeps_coordination());
        // the weakest: σ0 (ln(1/0.98))^(1/m) is lower for m = 5 than for m = 10
        let s = m.initial_stress(0.98, &[true, true]).unwrap();
        assert_eq!(s, m.get(1).initial_stress(0.98).unwrap());
        let only_strong = m.initial_stress(0.98, &[true, false]).unwrap();
        assert!(only_strong > s);
    }

    #[test]
    fn a_bad_value_names_its_position() {
        let e = Materials::from_sets(&[[5.0, 4.0, 1.0], [5.0, -1.0, 1.0]], &[0, 1]).unwrap_err();
        let text = e.to_string();
        assert!(text.contains("a must be") || text.contains("a:"), "{text}");
        assert!(text.contains("initial triangle 1"), "{text}");
    }

    #[test]
    fn at_most_256_materials() {
        let sets: Vec<[f64; 3]> = (0..257).map(|k| [5.0, 4.0, 1.0 + k as f64]).collect();
        let map: Vec<u8> = (0..=255).collect();
        assert_eq!(
            Materials::from_sets(&sets[..256], &map).unwrap().0.len(),
            256
        );
        assert!(Materials::from_sets(&sets, &map).is_err());
        assert!(
            Materials::from_sets(&sets[..2], &[0, 2]).is_err(),
            "an index of no set"
        );
    }
}
