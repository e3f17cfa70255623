"""python -m echinus.eval.crosscheck --out DIR [--quick]"""

from echinus.eval.crosscheck import main

raise SystemExit(main())
