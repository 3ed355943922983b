"""The benchmark lab: figures of the product's cost on this machine (``bench``, ``ric bench``)
and a two-host check (``probe``). It stays in the source checkout: the installed package
(pyproject's ``packages``) leaves it out, and ``ric bench`` says so where it is missing."""
