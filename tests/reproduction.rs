//! The reproduction study's table in papers/REPRODUCTION.md is regenerated
//! here and must match byte for byte; and its headline facts are asserted.

mod common;

use gridpoll::study::reproduce::{markdown, study, PAPER_ALLOCATION, PAPER_SEQUENCE};

#[test]
fn study_table_in_papers_is_up_to_date() {
    let rows = study(&common::paper()).unwrap();
    let doc = std::fs::read_to_string(common::root().join("papers/REPRODUCTION.md")).unwrap();
    let begin = doc
        .find("<!-- study-table:begin -->\n")
        .expect("begin marker")
        + "<!-- study-table:begin -->\n".len();
    let end = doc.find("<!-- study-table:end -->").expect("end marker");
    assert_eq!(
        &doc[begin..end],
        markdown(&rows),
        "regenerate with `gridpoll reproduce scenarios/paper.toml`"
    );
}

#[test]
fn greedy_with_identity_prior_reproduces_the_published_sequence_and_table() {
    let s = common::paper();
    let p = s.problem().unwrap();
    let g = gridpoll::schedule::from_name("greedy", &Default::default())
        .unwrap()
        .schedule(&p)
        .unwrap();
    let seq: Vec<usize> = g.slots.iter().map(|x| x[0] + 1).collect();
    assert_eq!(seq, PAPER_SEQUENCE.to_vec());
    assert_eq!(g.allocation(3), PAPER_ALLOCATION.to_vec());
}
