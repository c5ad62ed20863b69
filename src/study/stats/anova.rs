//! Analyses of variance: one-way (as `scipy.stats.f_oneway`) and two-way
//! with Type II sums of squares (as statsmodels' `anova_lm(typ=2)`).

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use super::{NotComputable, Result, check_finite, f_upper_p, is_constant, mean, sum_sq_dev};

/// An F test: the statistic and its upper-tail p-value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FTest {
    /// F = (SS_term / df_term) / (SS_residual / df_residual), dimensionless.
    pub f: f64,
    pub p: f64,
}

/// One-way ANOVA over k groups, as `scipy.stats.f_oneway`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OneWayAnova {
    /// Between-groups sum of squares Σ nᵢ (ȳᵢ − ȳ)², in the unit² of y.
    pub ss_between: f64,
    /// Within-groups sum of squares Σᵢ Σ (y − ȳᵢ)², in the unit² of y.
    pub ss_within: f64,
    /// k − 1.
    pub df_between: usize,
    /// N − k.
    pub df_within: usize,
    pub f: f64,
    pub p: f64,
}

/// One-way ANOVA; needs ≥ 2 groups, each nonempty (a group of one is fine),
/// N > k, and some variation within groups.
pub fn one_way_anova<G: AsRef<[f64]>>(groups: &[G]) -> Result<OneWayAnova> {
    let k = groups.len();
    if k < 2 {
        return Err(NotComputable::TooFewGroups { got: k });
    }
    for (index, g) in groups.iter().enumerate() {
        check_finite(g.as_ref())?;
        if g.as_ref().is_empty() {
            return Err(NotComputable::EmptyGroup { index });
        }
    }
    let n: usize = groups.iter().map(|g| g.as_ref().len()).sum();
    if n <= k {
        return Err(NotComputable::NoResidualDf);
    }
    let grand = groups.iter().flat_map(|g| g.as_ref()).sum::<f64>() / n as f64;
    let (mut ss_between, mut ss_within) = (0.0, 0.0);
    let mut all_constant = true;
    for g in groups {
        let g = g.as_ref();
        let m = mean(g);
        ss_between += g.len() as f64 * (m - grand) * (m - grand);
        ss_within += sum_sq_dev(g, m);
        all_constant &= is_constant(g);
    }
    if all_constant {
        return Err(NotComputable::ZeroResidual);
    }
    let (df_between, df_within) = (k - 1, n - k);
    let f = (ss_between / df_between as f64) / (ss_within / df_within as f64);
    Ok(OneWayAnova {
        ss_between,
        ss_within,
        df_between,
        df_within,
        f,
        p: f_upper_p(f, df_between as f64, df_within as f64),
    })
}

/// One term of an ANOVA table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AnovaTerm {
    /// Type II sum of squares, in the unit² of y.
    pub sum_sq: f64,
    /// Degrees of freedom: the rank the term adds to the design.
    pub df: usize,
    /// The F test of the term; not computable when df = 0.
    #[serde(serialize_with = "super::serialize_computed")]
    pub test: Result<FTest>,
}

/// The residual line of an ANOVA table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Residual {
    /// Residual sum of squares of the full model, in the unit² of y.
    pub sum_sq: f64,
    /// N − rank of the full model's design.
    pub df: usize,
}

/// Two-way ANOVA with interaction, Type II sums of squares, as statsmodels
/// `anova_lm(ols("y ~ C(a)*C(b)", data).fit(), typ=2)` on a complete design.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TwoWayAnova {
    /// Observations used.
    pub n: usize,
    /// Factor A (the rows of the grid): SS(A | B).
    pub a: AnovaTerm,
    /// Factor B (the columns of the grid): SS(B | A).
    pub b: AnovaTerm,
    /// The interaction: SS(A×B | A, B).
    pub interaction: AnovaTerm,
    pub residual: Residual,
}

/// Least-squares projection of `y` on the columns of `x`: the fitted values
/// and the rank of `x` (singular values above `max σ · max(N, p) · ε`, the
/// rule of numpy's `matrix_rank`).
fn project(x: &DMatrix<f64>, y: &DVector<f64>) -> (DVector<f64>, usize) {
    let svd = x.clone().svd(true, false);
    let u = svd.u.expect("U requested");
    let s = &svd.singular_values;
    let tol = s.max() * x.nrows().max(x.ncols()) as f64 * f64::EPSILON;
    let mut fitted = DVector::zeros(y.len());
    let mut rank = 0;
    for (i, &si) in s.iter().enumerate() {
        if si > tol {
            let ui = u.column(i);
            fitted += ui * ui.dot(y);
            rank += 1;
        }
    }
    (fitted, rank)
}

/// Two-way ANOVA over a grid of cells: `cells[i][j]` holds the observations
/// at level i of factor A and level j of factor B. Cells may be empty: every
/// degree of freedom comes from the rank of the design matrices (treatment
/// coding), so a missing cell costs the interaction one df instead of
/// producing a spurious term. Sums of squares by model comparison:
///
/// - SS(A | B)      = RSS(B) − RSS(A + B)
/// - SS(B | A)      = RSS(A) − RSS(A + B)
/// - SS(A×B | A, B) = RSS(A + B) − RSS(A × B)
///
/// each computed as ‖ŷ_larger − ŷ_smaller‖² (nested projections), with
/// df = the difference of the two designs' ranks.
pub fn two_way_anova<C: AsRef<[f64]>>(cells: &[Vec<C>]) -> Result<TwoWayAnova> {
    let grid = Grid::of(cells)?;
    let obs = &grid.obs;
    let n = obs.len();
    let grand = obs.iter().map(|o| o.2).sum::<f64>() / n as f64;
    // Centred: the fits all have an intercept, so nothing changes but the
    // rounding.
    let y = DVector::from_iterator(n, obs.iter().map(|o| o.2 - grand));

    let (fit_a, rank_a) = project(&grid.design(Model::A), &y);
    let (fit_b, rank_b) = project(&grid.design(Model::B), &y);
    let (fit_add, rank_add) = project(&grid.design(Model::Additive), &y);
    let (fit_full, rank_full) = project(&grid.design(Model::Full), &y);

    if n <= rank_full {
        return Err(NotComputable::NoResidualDf);
    }
    let df_res = n - rank_full;
    // Zero exactly when every cell is constant; the projection would leave
    // rounding noise of order ε‖y‖ instead.
    let cells_constant = cells
        .iter()
        .flatten()
        .all(|c| c.as_ref().is_empty() || is_constant(c.as_ref()));
    if cells_constant {
        return Err(NotComputable::ZeroResidual);
    }
    let rss = (&y - &fit_full).norm_squared();
    let mse = rss / df_res as f64;
    Ok(TwoWayAnova {
        n,
        a: term(&fit_add, &fit_b, rank_add - rank_b, mse, df_res),
        b: term(&fit_add, &fit_a, rank_add - rank_a, mse, df_res),
        interaction: term(&fit_full, &fit_add, rank_full - rank_add, mse, df_res),
        residual: Residual {
            sum_sq: rss,
            df: df_res,
        },
    })
}

/// A term of the table from the fits of the larger and the smaller model,
/// `df` apart, against the full model's mean square error `mse`.
fn term(
    larger: &DVector<f64>,
    smaller: &DVector<f64>,
    df: usize,
    mse: f64,
    df_res: usize,
) -> AnovaTerm {
    let sum_sq = (larger - smaller).norm_squared();
    let test = if df == 0 {
        Err(NotComputable::NoTermDf)
    } else {
        let f = sum_sq / df as f64 / mse;
        Ok(FTest {
            f,
            p: f_upper_p(f, df as f64, df_res as f64),
        })
    };
    AnovaTerm { sum_sq, df, test }
}

/// The models compared: factor A alone, B alone, both (additive), and both
/// with their interaction.
#[derive(Clone, Copy, PartialEq)]
enum Model {
    A,
    B,
    Additive,
    Full,
}

/// A two-way grid's observations in the cells' order, each with its level
/// i of factor A and j of factor B.
struct Grid {
    obs: Vec<(usize, usize, f64)>,
    levels_a: usize,
    levels_b: usize,
}

impl Grid {
    /// The observations of a rectangular grid of finite values in which
    /// each factor has at least two levels observed.
    fn of<C: AsRef<[f64]>>(cells: &[Vec<C>]) -> Result<Grid> {
        let levels_b = cells.first().map_or(0, Vec::len);
        for (row, r) in cells.iter().enumerate() {
            if r.len() != levels_b {
                return Err(NotComputable::RaggedGrid {
                    row,
                    got: r.len(),
                    expected: levels_b,
                });
            }
        }
        let levels_a = cells.len();
        let mut obs: Vec<(usize, usize, f64)> = Vec::new();
        for (i, r) in cells.iter().enumerate() {
            for (j, c) in r.iter().enumerate() {
                check_finite(c.as_ref())?;
                obs.extend(c.as_ref().iter().map(|&y| (i, j, y)));
            }
        }
        let used = |along_a: bool| {
            let count = if along_a { levels_a } else { levels_b };
            (0..count)
                .filter(|&l| {
                    obs.iter()
                        .any(|&(i, j, _)| if along_a { i == l } else { j == l })
                })
                .count()
        };
        for (along_a, factor) in [(true, "A"), (false, "B")] {
            let got = used(along_a);
            if got < 2 {
                return Err(NotComputable::TooFewLevels { factor, got });
            }
        }
        Ok(Grid {
            obs,
            levels_a,
            levels_b,
        })
    }

    /// The design matrix of `model` in treatment coding: intercept, A
    /// levels 1.., B levels 1.., products.
    fn design(&self, model: Model) -> DMatrix<f64> {
        let (levels_a, levels_b) = (self.levels_a, self.levels_b);
        let with_a = model != Model::B;
        let with_b = model != Model::A;
        let with_ab = model == Model::Full;
        let indicator = |on: bool| if on { 1.0 } else { 0.0 };
        let rows: Vec<Vec<f64>> = self
            .obs
            .iter()
            .map(|&(i, j, _)| {
                let mut row = vec![1.0];
                if with_a {
                    row.extend((1..levels_a).map(|l| indicator(i == l)));
                }
                if with_b {
                    row.extend((1..levels_b).map(|m| indicator(j == m)));
                }
                if with_ab {
                    for l in 1..levels_a {
                        row.extend((1..levels_b).map(|m| indicator(i == l && j == m)));
                    }
                }
                row
            })
            .collect();
        DMatrix::from_fn(self.obs.len(), rows[0].len(), |r, c| rows[r][c])
    }
}

#[cfg(test)]
mod tests {
    use super::super::{close, t_two_sided_p};
    use super::*;

    #[test]
    fn one_way_anova_of_hand_computed_groups() {
        // groups 1,2,3 | 4,5,6: SSB = 2·3·1.5² = 13.5, SSW = 4, F = 13.5 / 1
        let a = one_way_anova(&[vec![1.0, 2.0, 3.0], vec![4.0, 5.0, 6.0]]).unwrap();
        assert!(close(a.ss_between, 13.5, 1e-14));
        assert!(close(a.ss_within, 4.0, 1e-14));
        assert_eq!((a.df_between, a.df_within), (1, 4));
        assert!(close(a.f, 13.5, 1e-14));
        // F(1, 4) = t(4)²: p equals the pooled t-test's
        assert!(close(a.p, t_two_sided_p(13.5_f64.sqrt(), 4.0), 1e-12));
    }

    #[test]
    fn one_way_anova_refuses_degenerate_designs() {
        assert_eq!(
            one_way_anova(&[vec![1.0, 2.0]]),
            Err(NotComputable::TooFewGroups { got: 1 })
        );
        assert_eq!(
            one_way_anova(&[vec![1.0, 2.0], vec![]]),
            Err(NotComputable::EmptyGroup { index: 1 })
        );
        assert_eq!(
            one_way_anova(&[vec![1.0], vec![2.0]]),
            Err(NotComputable::NoResidualDf)
        );
        assert_eq!(
            one_way_anova(&[vec![1.0, 1.0], vec![2.0, 2.0]]),
            Err(NotComputable::ZeroResidual)
        );
    }

    #[test]
    fn two_way_anova_of_a_balanced_additive_grid() {
        // y = row effect (0, 2) + column effect (0, 1) ± 1: no interaction.
        let cells = vec![
            vec![vec![-1.0, 1.0], vec![0.0, 2.0]],
            vec![vec![1.0, 3.0], vec![2.0, 4.0]],
        ];
        let t = two_way_anova(&cells).unwrap();
        // balanced: SS_A = 8·1² = 8, SS_B = 8·0.5² = 2, SS_AB = 0, RSS = 8
        assert!(close(t.a.sum_sq, 8.0, 1e-12), "{t:?}");
        assert!(close(t.b.sum_sq, 2.0, 1e-12), "{t:?}");
        assert!(t.interaction.sum_sq.abs() < 1e-12, "{t:?}");
        assert!(close(t.residual.sum_sq, 8.0, 1e-12), "{t:?}");
        assert_eq!(
            (t.a.df, t.b.df, t.interaction.df, t.residual.df),
            (1, 1, 1, 4)
        );
        assert!(close(t.a.test.clone().unwrap().f, 4.0, 1e-12));
    }

    #[test]
    fn two_way_anova_with_an_empty_cell_gives_the_interaction_one_df() {
        // 3 × 2 with cell (2, 1) empty, as study 1's strategy condition.
        let cells = vec![
            vec![vec![1.0, 2.0, 4.0], vec![2.0, 3.0]],
            vec![vec![3.0, 5.0], vec![1.0, 4.0, 4.0]],
            vec![vec![2.0, 6.0, 7.0], vec![]],
        ];
        let t = two_way_anova(&cells).unwrap();
        assert_eq!((t.a.df, t.b.df, t.interaction.df), (2, 1, 1));
        assert_eq!(t.residual.df, 13 - 5);
        // RSS of the cell-means model, by hand.
        let rss: f64 = cells
            .iter()
            .flatten()
            .filter(|c| !c.is_empty())
            .map(|c| sum_sq_dev(c, mean(c)))
            .sum();
        assert!(close(t.residual.sum_sq, rss, 1e-12));
    }

    #[test]
    fn two_way_anova_without_spare_cells_has_no_interaction_test() {
        // Only the three cells of a "corner": the interaction adds no rank.
        let cells = vec![
            vec![vec![1.0, 2.0], vec![3.0, 5.0]],
            vec![vec![2.0, 4.0], vec![]],
        ];
        let t = two_way_anova(&cells).unwrap();
        assert_eq!(t.interaction.df, 0);
        assert_eq!(t.interaction.test, Err(NotComputable::NoTermDf));
        assert!(t.a.test.is_ok() && t.b.test.is_ok());
        let ragged = vec![vec![vec![1.0]], vec![vec![1.0], vec![2.0]]];
        assert!(matches!(
            two_way_anova(&ragged),
            Err(NotComputable::RaggedGrid { row: 1, .. })
        ));
    }
}
