from intentlab.commands import main

main()
