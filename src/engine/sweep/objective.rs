//! The best point and the Pareto front of a sweep, over the scores of its feasible points.

/// Whether a goal is to be made small or large.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sense {
    Minimize,
    Maximize,
}

impl Sense {
    /// `x` as a number to minimise (a maximised goal negated).
    pub fn minimised(self, x: f64) -> f64 {
        match self {
            Sense::Minimize => x,
            Sense::Maximize => -x,
        }
    }
}

/// `a` dominates `b`: no worse in every goal and better in one (both minimised).
fn dominates(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| x <= y) && a.iter().zip(b).any(|(x, y)| x < y)
}

/// Over the feasible points' `(index, goals)`, every goal minimised ([`Sense::minimised`]): the
/// best index (lowest first goal, the lower index on a tie) and, with two goals, the Pareto
/// front (the indices no other point dominates, ascending).
pub fn choose(scored: &[(usize, Vec<f64>)], goals: usize) -> (Option<usize>, Option<Vec<usize>>) {
    let best = scored.iter().min_by(|(i, a), (j, b)| a[0].total_cmp(&b[0]).then(i.cmp(j))).map(|(i, _)| *i);
    let pareto = (goals == 2).then(|| {
        let mut front: Vec<usize> = scored
            .iter()
            .filter(|(_, s)| !scored.iter().any(|(_, other)| dominates(other, s)))
            .map(|(i, _)| *i)
            .collect();
        front.sort_unstable();
        front
    });
    (best, pareto)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force over a small grid: the front is every feasible point no other feasible point
    /// beats in both goals, and best is the feasible minimum of the first goal.
    #[test]
    fn best_and_pareto_match_brute_force() {
        let pairs: Vec<(f64, f64, bool)> =
            (0..30).map(|i| (((i * 7) % 11) as f64, ((i * 5) % 13) as f64, i % 4 != 3)).collect();
        // Force minimised, p80 maximised.
        let scored: Vec<(usize, Vec<f64>)> = pairs
            .iter()
            .enumerate()
            .filter(|(_, p)| p.2)
            .map(|(i, &(x, y, _))| (i, vec![Sense::Minimize.minimised(x), Sense::Maximize.minimised(y)]))
            .collect();
        let (best, pareto) = choose(&scored, 2);
        let feasible: Vec<usize> = (0..30).filter(|&i| pairs[i].2).collect();
        let beats = |j: usize, i: usize| {
            let (a, b) = (pairs[j], pairs[i]);
            a.0 <= b.0 && a.1 >= b.1 && (a.0 < b.0 || a.1 > b.1)
        };
        let front: Vec<usize> = feasible.iter().copied().filter(|&i| !feasible.iter().any(|&j| beats(j, i))).collect();
        assert_eq!(pareto, Some(front));
        let min = feasible.iter().map(|&i| pairs[i].0).fold(f64::INFINITY, f64::min);
        assert_eq!(best, feasible.iter().copied().find(|&i| pairs[i].0 == min));
    }

    #[test]
    fn one_goal_has_no_front_and_ties_take_the_lower_index() {
        let scored = vec![(4, vec![1.0]), (2, vec![1.0]), (7, vec![3.0])];
        assert_eq!(choose(&scored, 1), (Some(2), None));
        assert_eq!(choose(&[], 1), (None, None));
        assert_eq!(choose(&[], 2), (None, Some(vec![])));
    }
}
