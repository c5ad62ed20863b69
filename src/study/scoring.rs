//! Scoring of answers (paper §6.1) and helpful environments (§6.2).

/// The confidence score of one answer: +confidence when correct, −confidence
/// when wrong.
pub fn confidence_score(correct: bool, confidence: u8) -> i32 {
    if correct {
        i32::from(confidence)
    } else {
        -i32::from(confidence)
    }
}

/// Helpful environments shown in strategy A, given x training examples in A
/// and y in the opposite strategy B of the same class: x if x > 0, else −y.
pub fn helpful_environments(in_strategy: usize, in_opposite: usize) -> i64 {
    if in_strategy > 0 {
        in_strategy as i64
    } else {
        -(in_opposite as i64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrong_and_confident_scores_worst() {
        assert_eq!(confidence_score(true, 5), 5);
        assert_eq!(confidence_score(false, 1), -1);
        assert_eq!(confidence_score(false, 5), -5);
    }

    #[test]
    fn helpful_environments_count_the_shown_strategy_or_minus_the_opposite() {
        assert_eq!(helpful_environments(2, 3), 2);
        assert_eq!(helpful_environments(0, 3), -3);
        assert_eq!(helpful_environments(0, 0), 0);
    }
}
