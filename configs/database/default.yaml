# The old name of `empty` (database=default keeps working): no database, start empty.
defaults:
  - empty
  - _self_
