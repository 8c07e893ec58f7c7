# Thin aliases for ./stack (which creates the virtual environment itself).
.PHONY: demo test test-all lint gen-msgs
demo:
	./stack demo
test:
	./stack test
test-all:
	./stack test-all
lint:
	./stack lint
gen-msgs:
	./stack gen-msgs
