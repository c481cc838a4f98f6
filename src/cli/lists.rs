//! The one list syntax of every subcommand that takes seeds, team sizes or episodes
//! (`train --seeds`, `sweep --seeds --teams`, `predict --seeds`, `render --episodes`):
//! `N` is that one value; `A..B` is A to B with both ends included (`A..=B` is the same,
//! as in "sizes 1..20"); commas join them, so `0..4,9` is 0 1 2 3 4 9. A value given
//! twice is refused, and so is an empty range.

/// The most values one list may name: a typo such as `0..10000000000` is refused
/// instead of filling the memory.
pub const MAX_LIST_LEN: u64 = 100_000;

/// The values `text` names, in the order given; `what` names one value in errors
/// ("seed", "team size", "episode").
pub fn parse_list(text: &str, what: &str) -> Result<Vec<u64>, String> {
    let number = |s: &str| {
        s.trim()
            .parse::<u64>()
            .map_err(|_| format!("`{}` is not a {what} (a whole number >= 0)", s.trim()))
    };
    let mut values = Vec::new();
    for part in text.split(',').map(str::trim) {
        if part.is_empty() {
            return Err(format!("`{text}` has an empty item"));
        }
        let range = part
            .split_once("..=")
            .or_else(|| part.split_once(".."))
            .map(|(a, b)| (number(a), number(b)));
        match range {
            Some((a, b)) => {
                let (a, b) = (a?, b?);
                if a > b {
                    return Err(format!("`{part}` is empty ({a} > {b})"));
                }
                if b - a >= MAX_LIST_LEN || values.len() as u64 + (b - a) >= MAX_LIST_LEN {
                    return Err(format!("`{text}` names more than {MAX_LIST_LEN} {what}s"));
                }
                values.extend(a..=b);
            }
            None => values.push(number(part)?),
        }
    }
    let mut sorted = values.clone();
    sorted.sort_unstable();
    if let Some(pair) = sorted.windows(2).find(|w| w[0] == w[1]) {
        return Err(format!("{what} {} is given twice", pair[0]));
    }
    Ok(values)
}

/// `values` written back in the same syntax, runs of consecutive values as `A..B`:
/// what a subcommand passes to a child (`predict` to `train`) and prints.
pub fn format_list(values: &[u64]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < values.len() {
        let mut j = i;
        while j + 1 < values.len() && values[j + 1] == values[j] + 1 {
            j += 1;
        }
        parts.push(if j == i {
            values[i].to_string()
        } else {
            format!("{}..{}", values[i], values[j])
        });
        i = j + 1;
    }
    parts.join(",")
}

/// Seeds, in the order given.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SeedList(pub Vec<u64>);

/// `--seeds` of every subcommand.
pub fn parse_seeds(text: &str) -> Result<SeedList, String> {
    parse_list(text, "seed").map(SeedList)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bare_number_is_that_one_and_a_range_includes_both_ends() {
        assert_eq!(parse_list("10", "seed"), Ok(vec![10]));
        assert_eq!(parse_list("0..3", "seed"), Ok(vec![0, 1, 2, 3]));
        assert_eq!(parse_list("0..=3", "seed"), parse_list("0..3", "seed"));
        assert_eq!(parse_list("5..5", "seed"), Ok(vec![5]));
        assert_eq!(parse_list(" 9, 0..2 ", "seed"), Ok(vec![9, 0, 1, 2]));
    }

    #[test]
    fn bad_lists_are_refused_naming_what_is_wrong() {
        let err = |text: &str| parse_list(text, "seed").expect_err(text);
        assert!(err("3..1").contains("empty (3 > 1)"));
        assert!(err("1,2,1").contains("seed 1 is given twice"));
        assert!(err("0..2,2").contains("seed 2 is given twice"));
        assert!(err("x").contains("`x` is not a seed"));
        assert!(err("-1").contains("`-1` is not a seed"));
        assert!(err("1,,2").contains("empty item"));
        assert!(err("").contains("empty item"));
        assert!(err("0..18446744073709551615").contains("more than 100000 seeds"));
    }

    #[test]
    fn lists_are_written_back_in_the_same_syntax() {
        for text in ["0..99", "3,23,43", "0..4,9", "7", "2..3,5..6"] {
            let values = parse_list(text, "seed").expect(text);
            assert_eq!(format_list(&values), text);
            assert_eq!(parse_list(&format_list(&values), "seed"), Ok(values));
        }
    }
}
