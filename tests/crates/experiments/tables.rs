//! The tables' rows: the paper's strategies, their labels, the table numbers.

use stc_experiments::{Strategy, TableId};

#[test]
fn strategies_line_up_with_the_paper_rows_and_parse_as_triggers() {
    for table in TableId::ALL {
        let rows = table.strategies();
        assert_eq!(rows.len(), 7);
        let scenario = stc_core::preset(table.preset()).unwrap();
        for s in &rows {
            scenario.clone().with_trigger(&s.trigger).unwrap();
        }
        assert_eq!(TableId::from_number(table.number()), Some(table));
    }
    assert_eq!(Strategy::periodic(0.1).label, "Periodic Ts = 100 ms");
    assert_eq!(Strategy::periodic(0.001).label, "Periodic Ts = 1 ms");
    assert_eq!(Strategy::periodic(1.0).label, "Periodic Ts = 1 s");
    assert_eq!(TableId::from_number(4), None);
}
